# Report §7's 3-D GER without the height hack, given what the report assumes GER has: prior successes.
# Without them (ddpg_per_ger_3d in results.yaml) no episode ever succeeds, so no Gaussian can be fitted.
# Here 4,000 transitions of the scripted controller (centre over the object, move down; no rotation)
# seed the buffer and the 3-D GER prior. Same budget and evaluation as results.yaml.
# Run: make results, or by hand:
#   kuka_rl burn-in --scripted --config config/ddpg_per_ger_3d.yaml --transitions 4000 \
#       --out runs/shipped/scripted_burn_in_3d.safetensors
#   kuka_rl experiment config/experiments/ger3d_demo.yaml
name: ger3d_demo
methods: [ddpg_per_ger_3d]
seeds: [0, 1, 2]
episodes: 400
overrides:
  learner_node.tensorboard: false
  learner_node.burn_in_file: runs/shipped/scripted_burn_in_3d.safetensors
parallel: 2
eval_episodes: 50
eval_splits: [default, test]
reference:
  ddpg_per_ger_3d: "(future work, §7)"
