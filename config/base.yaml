# base: the run settings every method in config/ shares; config/<method>.yaml holds only what it changes.
# Read first: `kuka_rl train --config config/<method>.yaml` merges this file, then the method file, over
# the schema defaults (kuka_rl.config.config_layers); kuka_rl launch passes the nodes both layers as
# `--params-file` (rewritten to `/**/<node>` keys so namespaced nodes match them) plus `-p config:=<method file>`.
# Every key's type, range, default and source: kuka_rl/config.py. per_alpha is left to the scheme (0.4 report,
# 0.6 schaul); per_error_bound 0 = auto (1.0; 2.0 with additive GER).
sim_node:
  ros__parameters:
    height_hack: true
    action_type: continuous
    objects: default
    num_objects: 1
    include_object_yaw: false
actor_node:
  ros__parameters:
    explore: true
    sim_timeout_s: 5.0
learner_node:
  ros__parameters:
    agent_params:
      hidden_sizes:
      - 400
      - 300
    seed: 0
    episodes: 50000
    batch_size: 64
    buffer_capacity: 100000
    warmup_steps: 1000
    updates_per_step: 1.0
    replay: uniform
    per_scheme: report
    per_error_bound: 0.0
    her: false
    her_strategy: final
    her_k: 4
    ger_mode: none
    ger_dim: 2
    ger_min_successes: 5
    ger_refit_every: 100
    burn_in_file: ''
    burn_in_transitions: 10000
    checkpoint_every: 1000
    tensorboard: true
