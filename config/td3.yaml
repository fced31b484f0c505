# td3: TD3 (Fujimoto et al. 2018)
# On config/base.yaml (the shared settings); `kuka_rl train --config config/td3.yaml` reads both.
learner_node:
  ros__parameters:
    method: td3
    agent: td3
    agent_params:
      noise_sigma: 0.1  # Fujimoto et al. 2018
