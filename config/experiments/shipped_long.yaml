# A longer candidate for the shipped policy (docs/results.md "The shipped policy"): config/experiments/shipped.yaml
# (the recipe with the silhouette features) for 4,500 episodes instead of 3,000, seed 0. Training is deterministic
# on one machine, so its first 3,000 episodes retrace the shipped seed 0's (docs/results/curves/shipped/recipe/seed0/)
# and the last 1,500 show what half as many episodes again are worth. Its best snapshot on 100 validation episodes
# of its own is evaluated greedily in the exact physics on 200 episodes per object set.
# Run (2026-12-24, a 2-core VM beside one other run: 1,931 s of training, 505 s of selection, about 3 minutes of
# evaluation):  kuka_rl experiment config/experiments/shipped_long.yaml
name: shipped_long
methods: [recipe]
seeds: [0]
episodes: 4500
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
parallel: 1
archive: docs/results/curves/shipped_long  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
