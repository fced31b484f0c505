# The shipped config (config/experiments/shipped.yaml: the recipe with the silhouette features, 3,000 episodes,
# seeds 0 and 1) trained in the exact physics instead of the fast profile. The fast profile grasps a few points more
# often than the exact physics, and the two disagree on about 8 % of the scenes (docs/environment.md, "Fidelity"):
# training in the physics that evaluation uses removes that mismatch, at about 2.5x the cost of an episode's
# simulation. The same protocol: each run's best snapshot on 100 validation episodes of its own (here in the exact
# physics), 200 exact-physics evaluation episodes per object set.
# Run (2026-12-24, a 2-core VM, two at once: about 2,280 s of training and 1,245 s of selection per run):
#   kuka_rl experiment config/experiments/shipped_exact.yaml
name: shipped_exact
methods: [recipe]
seeds: [0, 1]
episodes: 3000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
  sim_node.physics: exact
parallel: 2
archive: docs/results/curves/shipped_exact  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
