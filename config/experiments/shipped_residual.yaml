# The shipped config (config/experiments/shipped.yaml: the recipe with the silhouette features, 3,000 episodes,
# seeds 0 and 1) with a residual actor (`learner_node.agent_params.residual`): the action is clip(scripted(s) +
# mu(s)), where scripted is the footprint controller the burn-in plays (centre on the footprint, turn square to its
# long side; kuka_rl.agents.networks.ResidualActor) and the actor learns the correction. On the held-out scenes
# the shipped policy misses, it often ends 5-10 cm from the object, where the controller alone would have centred
# it. The same protocol: each run's best snapshot on 100 validation episodes of its own, 200 exact-physics
# evaluation episodes per object set.
#   kuka_rl experiment config/experiments/shipped_residual.yaml     (about 25 minutes per run, two at once on 2 cores)
name: shipped_residual
methods: [recipe]
seeds: [0, 1]
episodes: 3000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
  learner_node.agent_params.residual: true
parallel: 2
archive: docs/results/curves/shipped_residual  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
