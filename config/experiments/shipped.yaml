# The shipped policy (kuka_rl/assets/shipped_policy.*, docs/results.md): the report's best method,
# DDPG + PER + GER, with its success burn-in (report §4.4-4.5) taken from the scripted controller instead
# of a trained DDPG agent: 10,000 transitions from `kuka_rl burn-in --scripted` seed the PER buffer
# (priority = reward) and the GER prior is fitted from their successes. Two seeds; the one with the higher
# noise-free success on the training objects is exported (the held-out objects play no part in the choice).
# Run: make results (it writes the burn-in file first), or by hand:
#   kuka_rl burn-in --scripted --config config/ddpg_per_ger.yaml --transitions 10000 \
#       --out runs/shipped/scripted_burn_in.safetensors
#   kuka_rl experiment config/experiments/shipped.yaml
name: shipped
methods: [ddpg_per_ger]
seeds: [0, 1]
episodes: 2500
overrides:
  learner_node.tensorboard: false
  learner_node.burn_in_file: runs/shipped/scripted_burn_in.safetensors
parallel: 2
eval_episodes: 200
eval_splits: [default, test]
reference:
  ddpg_per_ger: "> 0.9 training; best model 95 % tested"
