# The report's six methods x 3 seeds at a small budget: a smoke test of the whole pipeline, not a result.
# Run: kuka_rl experiment config/experiments/report_smoke.yaml   (output: runs/experiments/report_smoke/)
name: report_smoke
methods: [ddqn, ddqn_per, ddpg, ddpg_per, ddpg_her, ddpg_per_ger]
seeds: [0, 1, 2]
episodes: 200
overrides:
  learner_node.tensorboard: false
# parallel: 4   # default: the core count
