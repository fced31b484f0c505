# ddpg_her: DDPG + hindsight experience replay, strategy final (report §4.3)
# On config/base.yaml (the shared settings); `kuka_rl train --config config/ddpg_her.yaml` reads both.
learner_node:
  ros__parameters:
    method: ddpg_her
    agent: ddpg
    agent_params:
      noise: gaussian  # report §3: pi(s) + N(0, 1)
      noise_sigma: 1.0
    her: true
