# The results study (docs/results.md): the report's six methods, then the beyond-report set, 3 seeds each.
# Budget: 400 episodes per run, so the 36 runs (plus their evaluations) fit in about an hour on 2 cores
# (~0.4 s per learning episode per process when two run at once). That is 0.8 % of the report's
# 50,000 episodes: it measures early learning, not convergence (docs/results.md says so per row).
# Run: kuka_rl experiment config/experiments/results.yaml   (output: runs/experiments/results/)
name: results
methods: [ddqn, ddqn_per, ddpg, ddpg_per, ddpg_her, ddpg_per_ger,
          td3, sac, ddpg_per_ger_scratch, ddpg_per_ger_potential, ddpg_per_ger_yaw, ddpg_per_ger_3d]
seeds: [0, 1, 2]
episodes: 400
overrides:
  learner_node.tensorboard: false
  learner_node.ger_burn_in_max_episodes: 100  # from-scratch GER: random burn-in capped at a quarter of the budget
parallel: 2
# After training: noise-free evaluation of each run's final checkpoint, 50 episodes on the 10 training
# objects (split "default") and 50 on the 100 held-out objects ("test"), evaluation seed 0 for all runs.
eval_episodes: 50
eval_splits: [default, test]
# The report's figure per method (at 50,000 episodes unless said), shown beside each row.
reference:
  ddqn: "~0.45 at convergence (after ~25k eps at 0.03-0.06); cum. 10,000"
  ddqn_per: "~0.47 at convergence; cum. 12,500"
  ddpg: "~65-70 %, converged by ~15,000 eps"
  ddpg_per: "above DDPG"
  ddpg_her: "not much above DDPG"
  ddpg_per_ger: "> 0.9 training; best model 95 % tested"
  td3: "(not in the report)"
  sac: "(not in the report)"
  ddpg_per_ger_scratch: "(future work, §7)"
  ddpg_per_ger_potential: "(future work, §7)"
  ddpg_per_ger_yaw: "(§2 diagnosis: no rotation cue)"
  ddpg_per_ger_3d: "(future work, §7)"
