# sac: SAC (Haarnoja et al. 2018)
# On config/base.yaml (the shared settings); `kuka_rl train --config config/sac.yaml` reads both.
learner_node:
  ros__parameters:
    method: sac
    agent: sac
