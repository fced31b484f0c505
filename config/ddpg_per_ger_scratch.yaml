# ddpg_per_ger_scratch: DDPG + PER + GER refit from scratch every N episodes (report §7)
# On config/base.yaml (the shared settings); `kuka_rl train --config config/ddpg_per_ger_scratch.yaml` reads both.
learner_node:
  ros__parameters:
    method: ddpg_per_ger_scratch
    agent: ddpg
    agent_params:
      noise: gaussian  # report §3: pi(s) + N(0, 1)
      noise_sigma: 1.0
    replay: per
    ger_mode: from_scratch
