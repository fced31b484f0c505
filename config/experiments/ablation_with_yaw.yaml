# (Named ablation_mix_*: the runs named ablation_* are of the ten-object recipe, config/experiments/ten_objects/.)
# Ablation of the recipe (docs/results.md): config/recipe.yaml with the object-yaw feature added (sin/cos of the
# object's yaw relative to the gripper), all else equal.
# (3 seeds, 1,500 episodes, selection on 100 validation episodes, 200 exact-physics evaluation episodes per split).
#   kuka_rl experiment config/experiments/ablation_with_yaw.yaml
name: ablation_mix_with_yaw
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_yaw: true
parallel: 2
archive: docs/results/curves/ablation_mix_with_yaw  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test]
select_episodes: 100
