# The beyond-report set at the report study's budget (config/experiments/report10k.yaml): 10,000 episodes,
# 2 seeds, fast physics for training, exact physics for every evaluation.
# - ddpg_per_ger_potential: the report's GER as potential-based shaping, from the same §4.4 burn-in as
#   ddpg_per_ger in report10k (kuka_rl burn-in --checkpoint
#   kuka_rl/assets/report_ddpg_per_ger_policy.json ..., see that file).
# - ddpg_per_ger_scratch: GER from scratch (report §7): random burn-in until every object has a success,
#   capped at a quarter of the budget.
# - ddpg_per_ger_yaw: object yaw in the observation; no burn-in (the DDPG agent of §4.4 has no yaw input),
#   its GER prior is fitted from the run's own first successes.
# - ddpg_per_ger_3d: no height hack, 3-D GER with a sigma floor of 3 cm (the scripted burn-in's successes
#   have a 1.5 cm spread in z), from 4,000 scripted transitions collected per run.
# Run (resumable):  kuka_rl experiment config/experiments/beyond10k.yaml   (output: runs/experiments/beyond10k/)
name: beyond10k
methods: [td3, sac, ddpg_per_ger_scratch, ddpg_per_ger_potential, ddpg_per_ger_yaw, ddpg_per_ger_3d]
seeds: [0, 1]
episodes: 10000
order: seed
overrides:
  sim_node.physics: fast
  learner_node.tensorboard: false
  learner_node.checkpoint_every: 250
method_overrides:
  ddpg_per_ger_scratch:
    learner_node.ger_burn_in_max_episodes: 2500
  ddpg_per_ger_potential:
    learner_node.burn_in_file: runs/study/shipped_ddpg_burn_in_10k.safetensors
  ddpg_per_ger_3d:
    learner_node.burn_in_scripted: true
    learner_node.burn_in_transitions: 4000
    learner_node.ger_min_sigma: 0.03
parallel: 2
archive: docs/results/curves/beyond10k  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test]
reference:
  td3: "(not in the report)"
  sac: "(not in the report)"
  ddpg_per_ger_scratch: "(future work, §7)"
  ddpg_per_ger_potential: "(future work, §7)"
  ddpg_per_ger_yaw: "(§2 diagnosis: no rotation cue)"
  ddpg_per_ger_3d: "(future work, §7)"
