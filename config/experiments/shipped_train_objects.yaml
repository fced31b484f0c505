# A candidate for the shipped policy that generalises: the recipe (config/recipe.yaml) on the 900-object training
# split, twice the default budget (3,000 episodes), seeds 0 and 1 (docs/results.md "Training on the 900-object
# split": at 1,500 episodes its runs were still learning, 0.858 held-out against 0.797 for the ten-object recipe).
# Each run's best snapshot on 100 validation episodes of the training split is evaluated greedily in the exact
# physics on 200 episodes of the ten default objects, the training split and the held-out objects.
#   kuka_rl experiment config/experiments/shipped_train_objects.yaml     (about 50 minutes per run on one core)
name: shipped_train_objects
methods: [recipe]
seeds: [0, 1]
episodes: 3000
overrides:
  learner_node.tensorboard: false
  sim_node.objects: train
parallel: 2
archive: docs/results/curves/shipped_train_objects  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, train, test]
select_episodes: 100
reference:
  recipe: ">= 96 % training objects, >= 93 % held-out (issue goal)"
