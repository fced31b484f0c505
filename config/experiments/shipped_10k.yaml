# The shipped policy (kuka_rl/assets/shipped_policy.*, docs/results.md "The shipped policy"; `make results`): the
# shipped config (config/experiments/shipped.yaml: the recipe with the silhouette features, seeds 0 and 1) for
# 10,000 episodes instead of 3,000, the seed with more successes on the ten default objects exported. The shipped seed 0
# (2026-12-24) continued config/experiments/shipped_long.yaml's run (4,500 episodes, itself config/experiments/
# shipped.yaml's seed 0 continued): its folder was copied to runs/experiments/shipped_10k/recipe/seed0 and the runner
# resumed it; from scratch (make results) both seeds train from the start. Each run's best snapshot among its last 30 (as many candidates as a
# 3,000-episode run has) on 100 validation episodes of its own is evaluated greedily in the exact physics on 200
# episodes per object set.
#   kuka_rl experiment config/experiments/shipped_10k.yaml     (about 1.5 hours for both, two at once on 2 cores)
name: shipped_10k
methods: [recipe]
seeds: [0, 1]
episodes: 10000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
parallel: 2
archive: docs/results/curves/shipped_10k  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
select_last: 30
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
