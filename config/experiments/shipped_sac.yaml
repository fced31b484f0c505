# A SAC candidate for the shipped policy (docs/results.md "The shipped policy"): config/experiments/shipped.yaml with
# the recipe's SAC variant (config/recipe_sac.yaml) in place of its TD3: silhouette features on the footprint, the
# mix, scripted burn-in, 3-step returns, 4 updates per step, critic LayerNorm, fast physics while training, 3,000
# episodes, two seeds. Each run's best snapshot on 100 validation episodes of its own is evaluated greedily in the
# exact physics on 200 episodes per object set.
# Run:  kuka_rl experiment config/experiments/shipped_sac.yaml
name: shipped_sac
methods: [recipe_sac]
seeds: [0, 1]
episodes: 3000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
parallel: 2
archive: docs/results/curves/shipped_sac  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe_sac: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
