# A candidate for the shipped policy (docs/results.md "The shipped policy"): the recipe (config/recipe.yaml, its
# episodes half on the ten default objects, half on the rest of the training split) for twice its budget, 3,000
# episodes, seeds 0 and 1. Each run's best snapshot on 100 validation episodes of its own draw is evaluated
# greedily in the exact physics on 200 episodes of the ten default objects, the held-out objects and the split.
# The recipe's runs (config/experiments/recipe.yaml) are these runs' first 1,500 episodes, same config and seeds:
# copying their folders (runs/experiments/recipe_mix/recipe/seed0, seed1) here resumes them from their checkpoints
# (agent and replay buffer) instead of training those episodes again.
#   kuka_rl experiment config/experiments/shipped_mix.yaml     (about 30 minutes per resumed run on one core)
name: shipped_mix
methods: [recipe]
seeds: [0, 1]
episodes: 3000
overrides:
  learner_node.tensorboard: false
parallel: 2
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
