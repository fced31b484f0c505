# ddpg_per: DDPG + prioritized replay (report §4.2)
# On config/base.yaml (the shared settings); `kuka_rl train --config config/ddpg_per.yaml` reads both.
learner_node:
  ros__parameters:
    method: ddpg_per
    agent: ddpg
    agent_params:
      noise: gaussian  # report §3: pi(s) + N(0, 1)
      noise_sigma: 1.0
    replay: per
