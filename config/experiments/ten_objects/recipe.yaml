# The recipe (config/recipe.yaml), 3 seeds x 1,500 episodes, for docs/results.md "The recipe": each run's best
# snapshot on 100 validation episodes (kuka_rl select: training objects, training physics, scenes of their own)
# is evaluated greedily in the exact physics on 200 episodes of the training and of the held-out objects.
#   kuka_rl experiment config/experiments/recipe.yaml     (make recipe)
name: recipe
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
parallel: 2
archive: docs/results/curves/recipe  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test]
select_episodes: 100
reference:
  recipe: ">= 90 % training objects, >= 88 % held-out (issue goal)"
