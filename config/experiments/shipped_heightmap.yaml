# The shipped config (config/experiments/shipped.yaml: the recipe with the silhouette features, 3,000 episodes,
# seeds 0 and 1) with the object's height map on top (`sim_node.include_object_heightmap`: its top surface on a
# 5 x 5 grid over the footprint rectangle, each cell's highest point relative to the object's highest, what a
# top-down depth camera with segmentation sees; kuka_rl.task.heightmap_features). The silhouette is a convex hull;
# the objects' collision shapes are unions of convex parts, and the held-out objects the shipped policy misses are
# mostly flat shapes it has not seen: the map shows their hollows, notches and steps. The same protocol: each run's
# best snapshot on 100 validation episodes of its own, 200 exact-physics evaluation episodes per object set.
# Run (2026-12-24, a 2-core VM, two at once: about 2,000 s of training and 650 s of selection per run):
#   kuka_rl experiment config/experiments/shipped_heightmap.yaml
name: shipped_heightmap
methods: [recipe]
seeds: [0, 1]
episodes: 3000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
  sim_node.include_object_heightmap: true
parallel: 2
archive: docs/results/curves/shipped_heightmap  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
