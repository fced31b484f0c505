# Ablation of the ten-object recipe (docs/results.md; ten_objects/recipe.yaml): config/recipe.yaml on the ten default objects, without the footprint features (and so with the centring-only scripted burn-in), all else equal
# (3 seeds, 1,500 episodes, selection on 100 validation episodes, 200 exact-physics evaluation episodes per split).
#   kuka_rl experiment config/experiments/ten_objects/ablation_no_footprint.yaml
name: ablation_no_footprint
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
  sim_node.objects: default  # the recipe before it drew from the mix
  sim_node.include_object_footprint: false
parallel: 2
archive: docs/results/curves/ablation_no_footprint  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test]
select_episodes: 100
