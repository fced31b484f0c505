# The shipped config (config/experiments/shipped.yaml: the recipe with the silhouette features, 3,000 episodes,
# seeds 0 and 1) with wider networks: [512, 512] for the actor and the critics instead of config/base.yaml's
# [400, 300] (about twice the cost of a gradient step), the same protocol: each run's best snapshot on 100
# validation episodes of its own, 200 exact-physics evaluation episodes per object set.
# Run (about 35-40 minutes per run, two at a time on 2 cores):  kuka_rl experiment config/experiments/shipped_wide.yaml
name: shipped_wide
methods: [recipe]
seeds: [0, 1]
episodes: 3000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
  learner_node.agent_params.hidden_sizes: [512, 512]
parallel: 2
archive: docs/results/curves/shipped_wide  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
