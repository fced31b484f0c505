# The recipe (config/recipe.yaml) trained on the 900-object training split instead of the ten default objects,
# all else equal: does seeing more shapes close the held-out gap (docs/results.md "Training on the 900-object
# split")? 3 seeds, 1,500 episodes, selection on 100 validation episodes (scenes of the training split), 200
# exact-physics evaluation episodes on the ten default objects, the training split and the held-out objects.
#   kuka_rl experiment config/experiments/recipe_train_objects.yaml
name: recipe_train_objects
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
  sim_node.objects: train
parallel: 2
archive: docs/results/curves/recipe_train_objects  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, train, test]
select_episodes: 100
reference:
  recipe: ">= 90 % training objects, >= 88 % held-out (issue goal)"
