# A candidate for the shipped policy (docs/results.md "The shipped policy"): the recipe with the silhouette
# features (config/experiments/recipe_silhouette.yaml: the footprint plus the silhouette's area centroid and its
# widths along the long axis) for twice the budget, 3,000 episodes, seeds 0 and 1. Each run's best snapshot on 100
# validation episodes of its own draw is evaluated greedily in the exact physics on 200 episodes of the ten default
# objects, the held-out objects and the training split.
# recipe_silhouette's runs are these runs' first 1,500 episodes, same config and seeds: copying their folders
# (runs/experiments/recipe_silhouette/recipe/seed0, seed1) here resumes them from their checkpoints (agent and
# replay buffer) instead of training those episodes again.
#   kuka_rl experiment config/experiments/shipped_silhouette.yaml     (about 40 minutes per resumed run on one core)
name: shipped_silhouette
methods: [recipe]
seeds: [0, 1]
episodes: 3000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
parallel: 2
archive: docs/results/curves/shipped_silhouette  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
