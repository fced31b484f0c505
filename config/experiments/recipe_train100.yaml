# The recipe (config/recipe.yaml) with more shapes to learn from: its episodes draw from the first 100 objects of
# the training split (`sim_node.objects: train100`, the ten default objects among them) instead of the ten alone.
# 3 seeds x 1,500 episodes; each run's best snapshot on 100 validation episodes of its own 100 objects; 200
# exact-physics evaluation episodes on the ten default objects, the 100 and the held-out objects (docs/results.md).
#   kuka_rl experiment config/experiments/recipe_train100.yaml
name: recipe_train100
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
  sim_node.objects: train100
parallel: 2
archive: docs/results/curves/recipe_train100  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train100]
select_episodes: 100
reference:
  recipe: ">= 90 % training objects, >= 88 % held-out (issue goal)"
