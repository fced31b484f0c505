# The shipped config (config/experiments/shipped.yaml: the recipe with the silhouette features, 3,000 episodes,
# seeds 0 and 1) with each transition also stored as its mirror image (learner_node.mirror_transitions: y -> -y,
# docs/algorithms.md): twice the data and mirrored shapes at no extra gradient steps, the same protocol: each run's
# best snapshot on 100 validation episodes of its own, 200 exact-physics evaluation episodes per object set.
# Run (about 20-25 minutes per run, two at a time on 2 cores):  kuka_rl experiment config/experiments/shipped_mirror.yaml
name: shipped_mirror
methods: [recipe]
seeds: [0, 1]
episodes: 3000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
  learner_node.mirror_transitions: true
parallel: 2
archive: docs/results/curves/shipped_mirror  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
