# ddpg: DDPG (report §4.1)
# On config/base.yaml (the shared settings); `kuka_rl train --config config/ddpg.yaml` reads both.
learner_node:
  ros__parameters:
    method: ddpg
    agent: ddpg
    agent_params:
      noise: gaussian  # report §3: pi(s) + N(0, 1)
      noise_sigma: 1.0
