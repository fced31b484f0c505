# The policy shipped until 2026-12-24 (docs/results.md "The shipped policy"; since then its seed 0 continued to
# 10,000 episodes, config/experiments/shipped_10k.yaml, is shipped): the recipe
# (config/recipe.yaml: TD3 with the object's footprint, episodes from the mix of objects, a scripted burn-in, 3-step
# returns, 4 updates per step, critic LayerNorm, the fast physics while training) with the silhouette features on
# top of the footprint (`sim_node.include_object_silhouette`: the convex hull's area centroid and its widths along
# the long axis, which tell an object from its half turn), for twice the recipe's budget: 3,000 episodes.
# The first 1,500 episodes of each seed are the runs of config/experiments/recipe_silhouette.yaml (same config,
# same seeds): copying those run folders here resumes them from their checkpoints instead of training them again.
# Two seeds; each run's best snapshot on 100 validation episodes of its own (its training draw, training physics)
# is evaluated greedily in the exact physics on 200 episodes per object set, and the seed with the higher success
# on the ten default objects is exported (the held-out objects play no part in the choice; a tie goes to seed 0).
# Run by hand (about 1.6 hours on 2 cores):
#   kuka_rl experiment config/experiments/shipped.yaml
#   kuka_rl export --checkpoint runs/experiments/shipped/recipe/seed0 --checkpoint runs/experiments/shipped/recipe/seed1 \
#       --select-by default --out kuka_rl/assets/shipped_policy
name: shipped
methods: [recipe]
seeds: [0, 1]
episodes: 3000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
parallel: 2
archive: docs/results/curves/shipped  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
