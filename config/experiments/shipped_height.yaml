# A candidate for the shipped policy (docs/results.md "The shipped policy"): the shipped config
# (config/experiments/shipped.yaml: the recipe with the silhouette features, 3,000 episodes, seeds 0 and 1) with the
# object's height on top (`sim_node.include_object_height`: its highest point relative to the end effector, what a
# top-down depth camera sees). Tried because the candidates' held-out misses are mostly flat objects (bench/
# misses_by_shape.py, docs/results.md "Which objects are missed": smallest side at most 3.2 cm missed in 15.2 % of
# their episodes, the others in 3.8-9.6 %), and the footprint and silhouette, seen from above, cannot tell a flat
# object from a tall one. Measured: no gain held-out over three evaluation seeds (docs/results.md).
# Same protocol as shipped.yaml: each run's best snapshot on 100 validation episodes of its own, 200 exact-physics
# evaluation episodes per object set, the seed with the higher success on the ten default objects is the pick.
# Run (about 1 hour on 2 cores):
#   kuka_rl experiment config/experiments/shipped_height.yaml
name: shipped_height
methods: [recipe]
seeds: [0, 1]
episodes: 3000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
  sim_node.include_object_height: true
parallel: 2
archive: docs/results/curves/shipped_height  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
