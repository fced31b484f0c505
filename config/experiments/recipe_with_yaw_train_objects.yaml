# The former recipe (config/recipe.yaml with the object-yaw feature, as in ablation_with_yaw.yaml) trained on the
# 900-object training split instead of the ten default objects: does seeing more shapes close the held-out gap
# (docs/results.md "Training on the 900-object split")? 3 seeds, 1,500 episodes, selection on 100 validation
# episodes (scenes of the training split), 200 exact-physics evaluation episodes on the ten default objects, the
# training split and the held-out objects.
#   kuka_rl experiment config/experiments/recipe_with_yaw_train_objects.yaml
name: recipe_with_yaw_train_objects
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
  sim_node.objects: train
  sim_node.include_object_yaw: true
parallel: 2
archive: docs/results/curves/recipe_with_yaw_train_objects  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, train, test]
select_episodes: 100
reference:
  recipe: ">= 90 % training objects, >= 88 % held-out (issue goal)"
