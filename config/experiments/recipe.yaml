# The recipe (config/recipe.yaml) with its episodes drawn half from the ten default objects and half from the other
# 890 of the training split (`sim_node.objects: mix`): the split's shapes for objects it has never seen (the
# 900-object runs led on the held-out objects), the ten as often as the recipe sees them in half its episodes (the
# ten-object runs led on those). 3 seeds x 1,500 episodes; each run's best snapshot on 100 validation episodes of its
# own draw; 200 exact-physics evaluation episodes on the ten default objects, the held-out objects and the split.
#   kuka_rl experiment config/experiments/recipe_mix.yaml
name: recipe_mix
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
  sim_node.objects: mix
parallel: 2
archive: docs/results/curves/recipe_mix  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 90 % training objects, >= 88 % held-out (issue goal)"
