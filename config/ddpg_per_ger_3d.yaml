# ddpg_per_ger_3d: DDPG + PER + 3-D GER, height hack off (report §7)
# On config/base.yaml (the shared settings); `kuka_rl train --config config/ddpg_per_ger_3d.yaml` reads both.
# GER prior mode fits from burn_in_file's successes (report §4.4-4.5) when given; otherwise from
# the first successful episodes as they arrive (fit once ger_min_successes are in).
sim_node:
  ros__parameters:
    height_hack: false
learner_node:
  ros__parameters:
    method: ddpg_per_ger_3d
    agent: ddpg
    agent_params:
      noise: gaussian  # report §3: pi(s) + N(0, 1)
      noise_sigma: 1.0
    replay: per
    ger_mode: prior
    ger_dim: 3
