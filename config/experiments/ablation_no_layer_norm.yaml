# (Named ablation_mix_*: the runs named ablation_* are of the ten-object recipe, config/experiments/ten_objects/.)
# Ablation of the recipe (docs/results.md): config/recipe.yaml without LayerNorm in the critics, all else equal
# (3 seeds, 1,500 episodes, selection on 100 validation episodes, 200 exact-physics evaluation episodes per split).
#   kuka_rl experiment config/experiments/ablation_no_layer_norm.yaml
name: ablation_mix_no_layer_norm
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
  learner_node.agent_params.critic_layer_norm: false
parallel: 2
archive: docs/results/curves/ablation_mix_no_layer_norm  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test]
select_episodes: 100
