# ddqn: Double DQN, discrete actions (report §2, baseline)
# On config/base.yaml (the shared settings); `kuka_rl train --config config/ddqn.yaml` reads both.
sim_node:
  ros__parameters:
    action_type: discrete
learner_node:
  ros__parameters:
    method: ddqn
    agent: ddqn
