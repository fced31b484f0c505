# Ablation of the ten-object recipe (docs/results.md; ten_objects/recipe.yaml): config/recipe.yaml on the ten default objects, with the object-yaw feature added (sin/cos of the
# object's yaw relative to the gripper), all else equal. This was the recipe until the ablation showed that, on top
# of the footprint, it costs success on both object sets (docs/results/recipe_with_yaw.json holds its first three
# seeds, run as the recipe; this file has the same resolved config and seeds, so it should give those runs again,
# which is not yet checked, and archives their curves).
# (3 seeds, 1,500 episodes, selection on 100 validation episodes, 200 exact-physics evaluation episodes per split).
#   kuka_rl experiment config/experiments/ten_objects/ablation_with_yaw.yaml
name: ablation_with_yaw
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
  sim_node.objects: default  # the recipe before it drew from the mix
  sim_node.include_object_yaw: true
parallel: 2
archive: docs/results/curves/ablation_with_yaw  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test]
select_episodes: 100
