# The shipped policy (kuka_rl/assets/shipped_policy.*, docs/results.md "The shipped policy"): the recipe
# (config/recipe.yaml: TD3 with the object's footprint, a scripted burn-in, 3-step returns, 4 updates
# per step, critic LayerNorm, the fast physics while training) on the ten default objects, as it was before it drew
# from the mix, with its default budget: seeds 0 and 1 are the runs of config/experiments/ten_objects/recipe.yaml
# (same config, same seeds).
# Two seeds; each run's best snapshot on 100 validation episodes of its own (training objects, training
# physics) is evaluated greedily in the exact physics on 200 episodes per object set, and the seed with the
# higher success on the **training** objects is exported (the held-out objects play no part in the choice).
# Run: make results, or by hand:
#   kuka_rl experiment config/experiments/shipped.yaml
#   kuka_rl export --checkpoint runs/experiments/shipped/recipe/seed0 --checkpoint runs/experiments/shipped/recipe/seed1 \
#       --select-by default --out kuka_rl/assets/shipped_policy
name: shipped
methods: [recipe]
seeds: [0, 1]
episodes: 1500
overrides:
  learner_node.tensorboard: false
  sim_node.objects: default  # the recipe before it drew from the mix
parallel: 2
eval_episodes: 200
eval_splits: [default, test]
select_episodes: 100
reference:
  recipe: ">= 96 % training objects, >= 93 % held-out (issue goal)"
