# The recipe (config/recipe.yaml) with its inputs normalized (`learner_node.normalize_features`: each feature as
# (x - centre) / spread from the task's geometry, kuka_rl.task.FEATURE_NORMALIZATION), all else equal: does input
# scale limit the policy's pose precision (docs/results.md "The shipped policy")? 3 seeds x 1,500 episodes, each
# run's best snapshot on 100 validation episodes, 200 exact-physics evaluation episodes per split.
#   kuka_rl experiment config/experiments/recipe_normalized.yaml
name: recipe_normalized
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
  learner_node.normalize_features: true
parallel: 2
archive: docs/results/curves/recipe_normalized  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (shipped-policy goal)"
