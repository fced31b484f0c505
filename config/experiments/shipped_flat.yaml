# The shipped config (config/experiments/shipped.yaml: the recipe with the silhouette features, 3,000 episodes,
# seeds 0 and 1) with its episodes drawn from `sim_node.objects: mix_flat` instead of the mix: half the episodes
# still on the ten default objects, and each of the other 243 flat objects of the training split (mesh box's
# smallest side at most 3.2 cm) drawn three times as often, 27 % of the episodes instead of 14 %. On the training
# split's evaluation scenes, the shipped protocol's candidates miss 0.205 of the episodes on such objects and
# 0.027-0.083 on the others (bench/misses_by_shape.py over their eval_train*.json). The same protocol: each run's
# best snapshot on 100 validation episodes of its own, 200 exact-physics evaluation episodes per object set.
#   kuka_rl experiment config/experiments/shipped_flat.yaml     (about 27 minutes per run, two at once on 2 cores)
name: shipped_flat
methods: [recipe]
seeds: [0, 1]
episodes: 3000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
  sim_node.objects: mix_flat
parallel: 2
archive: docs/results/curves/shipped_flat  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
