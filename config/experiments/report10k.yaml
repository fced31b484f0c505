# The report's six methods at 10,000 episodes, 3 seeds (docs/results.md "The report's study at 10,000 episodes").
# Trained in the fast physics (docs/environment.md: about 2x cheaper episodes, same success as exact physics),
# every evaluation in the exact physics. DDPG + PER + GER starts, as in report §4.4, from 10,000 transitions of
# an already trained DDPG agent (the formerly shipped DDPG + PER + GER policy, kept as kuka_rl/assets/report_ddpg_per_ger_policy.json;
# 66 % success while collecting), made once with
#   kuka_rl burn-in --checkpoint kuka_rl/assets/report_ddpg_per_ger_policy.json --transitions 10000 --physics fast --seed 0 \
#       --out runs/study/shipped_ddpg_burn_in_10k.safetensors
# and its GER prior is fitted from that burn-in's successes (ger_mode prior). PER gives burn-in transitions
# priority = reward and new ones 1.0 (report §4.2); HER relabels failed episodes only (report §4.3).
# Run (resumable; about 3,000 s per run with two at once, see docs/results.md):
#   kuka_rl experiment config/experiments/report10k.yaml      (output: runs/experiments/report10k/)
name: report10k
methods: [ddqn, ddqn_per, ddpg, ddpg_per, ddpg_her, ddpg_per_ger]
seeds: [0, 1, 2]
episodes: 10000
order: seed  # every method's seed 0 first, so a partial study already covers every method
overrides:
  sim_node.physics: fast
  learner_node.tensorboard: false
  learner_node.checkpoint_every: 250  # an interrupted run loses at most 250 episodes
method_overrides:
  ddpg_per_ger:
    learner_node.burn_in_file: runs/study/shipped_ddpg_burn_in_10k.safetensors
parallel: 2
archive: docs/results/curves/report10k  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test]
reference:
  ddqn: "~0.45 at convergence (after ~25k eps at 0.03-0.06); cum. 10,000"
  ddqn_per: "~0.47 at convergence; cum. 12,500"
  ddpg: "~65-70 %, converged by ~15,000 eps"
  ddpg_per: "above DDPG"
  ddpg_her: "not much above DDPG"
  ddpg_per_ger: "> 0.9 training; best model 95 % tested"
