# Ablation of the ten-object recipe (docs/results.md; ten_objects/recipe.yaml): config/recipe.yaml on the ten default objects, without the scripted burn-in (1,000 random warm-up steps instead, the base default), all else equal
# (3 seeds, 1,500 episodes, selection on 100 validation episodes, 200 exact-physics evaluation episodes per split).
#   kuka_rl experiment config/experiments/ten_objects/ablation_no_burn_in.yaml
name: ablation_no_burn_in
methods: [recipe]
seeds: [0, 1, 2]
episodes: 1500
overrides:
  learner_node.tensorboard: false
  sim_node.objects: default  # the recipe before it drew from the mix
  learner_node.burn_in_scripted: false
  learner_node.warmup_steps: 1000
parallel: 2
archive: docs/results/curves/ablation_no_burn_in  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test]
select_episodes: 100
