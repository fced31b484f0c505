# The recipe (config/recipe.yaml) without the object-yaw feature, trained on the 900-object training split: the two
# changes that each lifted held-out success (docs/results.md "Ablation" and "Training on the 900-object split"),
# together. 3 seeds, 1,500 episodes, selection on 100 validation episodes of the training split, 200 exact-physics
# evaluation episodes on the ten default objects, the training split and the held-out objects.
#   kuka_rl experiment config/experiments/recipe_no_yaw_train_objects.yaml
name: recipe_no_yaw_train_objects
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
  sim_node.objects: train
  sim_node.include_object_yaw: false
parallel: 2
archive: docs/results/curves/recipe_no_yaw_train_objects  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, train, test]
select_episodes: 100
reference:
  recipe: ">= 90 % training objects, >= 88 % held-out (issue goal)"
