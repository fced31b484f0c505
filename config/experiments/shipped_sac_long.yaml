# The SAC candidate for the shipped policy (config/experiments/shipped_sac.yaml) for half as many episodes again:
# 4,500. Its first 3,000 episodes per seed are the runs of shipped_sac.yaml (same config and seeds): copying those run
# folders here (runs/experiments/shipped_sac/recipe_sac/seedN -> runs/experiments/shipped_sac_long/recipe_sac/seedN)
# resumes them from their checkpoints. Each run's best snapshot on 100 validation episodes of its own is evaluated
# greedily in the exact physics on 200 episodes per object set.
# Run:  kuka_rl experiment config/experiments/shipped_sac_long.yaml
name: shipped_sac_long
methods: [recipe_sac]
seeds: [0, 1]
episodes: 4500
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
parallel: 2
archive: docs/results/curves/shipped_sac_long  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe_sac: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
