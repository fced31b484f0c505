# ddpg_per_ger_potential: DDPG + PER + potential-based GER shaping (report §7, Ng et al. 1999)
# On config/base.yaml (the shared settings); `kuka_rl train --config config/ddpg_per_ger_potential.yaml` reads both.
learner_node:
  ros__parameters:
    method: ddpg_per_ger_potential
    agent: ddpg
    agent_params:
      noise: gaussian  # report §3: pi(s) + N(0, 1)
      noise_sigma: 1.0
    replay: per
    ger_mode: potential
