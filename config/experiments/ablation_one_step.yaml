# (Named ablation_mix_*: the runs named ablation_* are of the ten-object recipe, config/experiments/ten_objects/.)
# Ablation of the recipe (docs/results.md): config/recipe.yaml with one-step returns, all else equal
# (3 seeds, 1,500 episodes, selection on 100 validation episodes, 200 exact-physics evaluation episodes per split).
#   kuka_rl experiment config/experiments/ablation_one_step.yaml
name: ablation_mix_one_step
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
  learner_node.n_step: 1
parallel: 2
archive: docs/results/curves/ablation_mix_one_step  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test]
select_episodes: 100
