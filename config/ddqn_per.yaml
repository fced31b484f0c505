# ddqn_per: Double DQN + prioritized replay (report §5)
# On config/base.yaml (the shared settings); `kuka_rl train --config config/ddqn_per.yaml` reads both.
sim_node:
  ros__parameters:
    action_type: discrete
learner_node:
  ros__parameters:
    method: ddqn_per
    agent: ddqn
    replay: per
