# The recipe (config/recipe.yaml: its episodes drawn half from the ten default objects, half from the other 890 of
# the training split), 3 seeds x 1,500 episodes, for docs/results.md "The recipe": each run's best snapshot on 100
# validation episodes of its own draw (kuka_rl select: the mix, training physics, scenes of their own) is evaluated
# greedily in the exact physics on 200 episodes of the ten default objects, the held-out objects and the split.
# Its runs were made as "recipe_mix" (the recipe with `sim_node.objects: mix` before the mix was in it); the name
# and archive stay, so the committed runs count as finished.
#   kuka_rl experiment config/experiments/recipe.yaml     (make recipe)
name: recipe_mix
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
parallel: 2
archive: docs/results/curves/recipe_mix  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 90 % ten default objects, >= 88 % held-out (issue goal)"
