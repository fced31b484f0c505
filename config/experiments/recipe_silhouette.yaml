# The recipe (config/recipe.yaml) with the silhouette features on top of the footprint
# (`sim_node.include_object_silhouette`: the area centroid of the silhouette's convex hull and its width at five
# stations along the footprint's long axis, kuka_rl.task.silhouette_features), all else equal: the rectangle cannot
# tell an object from its half turn, so does the shape inside it lift the policy's pose choice (docs/results.md
# "The shipped policy")? 3 seeds x 1,500 episodes, each run's best snapshot on 100 validation episodes,
# 200 exact-physics evaluation episodes per split.
#   kuka_rl experiment config/experiments/recipe_silhouette.yaml
name: recipe_silhouette
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
parallel: 2
archive: docs/results/curves/recipe_silhouette  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (shipped-policy goal)"
