# The shipped config (config/experiments/shipped.yaml: the recipe with the silhouette features, 3,000 episodes, seeds
# 0 and 1) trained in `sim_node.physics: fast_randomized`: the fast profile with each object's mass (0.67-1.5x, log-
# uniform) and lateral friction (0.7-1.1x) drawn per episode (kuka_rl/envs/physics.py). The held-out misses differ
# from policy to policy (docs/results.md, "Each policy misses its own scenes"): a grasp that holds over a range of
# dynamics should be one with margin. Selection runs in the training physics, as always; every evaluation is exact.
# Measured 2026-12-25: level with the shipped config (docs/results.md, "Nor does a physics-randomized training").
# The same protocol: each run's best snapshot on 100 validation episodes of its own, 200 exact-physics evaluation
# episodes per object set.
#   kuka_rl experiment config/experiments/shipped_randomized.yaml     (about 50 minutes of training for both, two at once on
#   2 cores, then about 10 of selection and evaluation)
name: shipped_randomized
methods: [recipe]
seeds: [0, 1]
episodes: 3000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
  sim_node.physics: fast_randomized
parallel: 2
archive: docs/results/curves/shipped_randomized  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
