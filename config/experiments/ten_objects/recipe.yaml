# The recipe as it was before it drew from the mix: config/recipe.yaml on the ten default objects only, 3 seeds x
# 1,500 episodes (docs/results.md, the ablation's "without the mix" row; the policy shipped until 2026-12-21 is its seed 1): each run's best
# snapshot on 100 validation episodes (kuka_rl select: training objects, training physics, scenes of their own)
# is evaluated greedily in the exact physics on 200 episodes of the training and of the held-out objects.
#   kuka_rl experiment config/experiments/ten_objects/recipe.yaml
name: recipe
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
  sim_node.objects: default  # the recipe before it drew from the mix
parallel: 2
archive: docs/results/curves/recipe  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test]
select_episodes: 100
reference:
  recipe: ">= 90 % training objects, >= 88 % held-out (issue goal)"
