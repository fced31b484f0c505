# The height candidate (config/experiments/shipped_height.yaml: the shipped config + sim_node.include_object_height)
# for 4,500 episodes instead of 3,000, seeds 0, 1 and 2. Copy the runs of shipped_height (seeds 0 and 1) into this
# experiment's folder first and the runner resumes them from their checkpoints at episode 3,000 (their first 3,000
# episodes are those runs; seed 2 trains from the start):
#   mkdir -p runs/experiments/shipped_height_long/recipe
#   cp -r runs/experiments/shipped_height/recipe/seed0 runs/experiments/shipped_height/recipe/seed1 \
#       runs/experiments/shipped_height_long/recipe/
#   kuka_rl experiment config/experiments/shipped_height_long.yaml
# Same protocol: each run's best snapshot over all 45 on 100 validation episodes of its own, 200 exact-physics
# evaluation episodes per object set, the seed with the higher success on the ten default objects is the pick.
name: shipped_height_long
methods: [recipe]
seeds: [0, 1, 2]
episodes: 4500
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
  sim_node.include_object_height: true
parallel: 2
archive: docs/results/curves/shipped_height_long  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
