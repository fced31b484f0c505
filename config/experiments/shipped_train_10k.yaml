# The shipped config at 10,000 episodes (config/experiments/shipped_10k.yaml: the recipe with the silhouette
# features) with every episode drawn from the 900 objects of the training split instead of the mix (half on the
# ten default objects). Each of the 890 other shapes then comes up about 11 times in a run instead of about 6:
# the shipped policy grasps the training split's objects no better than the held-out ones (182/200 and 188/200
# on evaluation seed 0). Does a shape seen twice as often get grasped more? (Measured 2026-12-24: no, level with the
# mix on every set; docs/results.md "Nor does training on the 900-object split".) The ten default objects come up
# in about 1 % of the episodes.
# The same protocol: the best snapshot among the last 30 on 100 validation episodes of its own training objects
# (here the training split), 200 exact-physics evaluation episodes per object set.
#   kuka_rl experiment config/experiments/shipped_train_10k.yaml   (6,649 s of training beside one other run here)
name: shipped_train_10k
methods: [recipe]
seeds: [0]
episodes: 10000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
  sim_node.objects: train
parallel: 1
archive: docs/results/curves/shipped_train_10k  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
select_last: 30
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
