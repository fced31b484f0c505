# (Named ablation_mix_*: the runs named ablation_* are of the ten-object recipe, config/experiments/ten_objects/.)
# Ablation of the recipe (docs/results.md): config/recipe.yaml with one update per environment step, all else equal
# (3 seeds, 1,500 episodes, selection on 100 validation episodes, 200 exact-physics evaluation episodes per split).
#   kuka_rl experiment config/experiments/ablation_utd1.yaml
name: ablation_mix_utd1
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
  learner_node.updates_per_step: 1.0
parallel: 2
archive: docs/results/curves/ablation_mix_utd1  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test]
select_episodes: 100
