# ddpg_per_ger: DDPG + PER + Gaussian extrinsic reward (report §4.5)
# On config/base.yaml (the shared settings); `kuka_rl train --config config/ddpg_per_ger.yaml` reads both.
# GER prior mode fits from burn_in_file's successes (report §4.4-4.5) when given; otherwise from
# the first successful episodes as they arrive (fit once ger_min_successes are in).
learner_node:
  ros__parameters:
    method: ddpg_per_ger
    agent: ddpg
    agent_params:
      noise: gaussian  # report §3: pi(s) + N(0, 1)
      noise_sigma: 1.0
    replay: per
    ger_mode: prior
