# A third seed of the shipped config (config/experiments/shipped.yaml: the recipe with the silhouette features,
# 3,000 episodes; seeds 0 and 1 are its runs), seed 2, the same protocol: its best snapshot on 100 validation
# episodes of its own, 200 exact-physics evaluation episodes per object set. The shipped rule, applied over the three
# seeds, keeps the one with the most successes on the ten default objects (a tie goes to the lower seed).
# Run (about 35 minutes alone on 2 cores):  kuka_rl experiment config/experiments/shipped_third_seed.yaml
name: shipped_third_seed
methods: [recipe]
seeds: [2]
episodes: 3000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
parallel: 1
archive: docs/results/curves/shipped_third_seed  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
