# A longer candidate for the shipped policy (docs/results.md "The shipped policy"): config/experiments/shipped_10k.yaml
# for 20,000 episodes, the same protocol (each run's best snapshot among its last 30 on 100 validation episodes of its
# own, 200 exact-physics evaluation episodes per object set). 10,000 episodes is the first lever that moved both
# object sets on every evaluation seed; this asks whether twice that moves them further. Seed 0 continues the shipped
# run: copy runs/experiments/shipped_10k/recipe/seed0 to runs/experiments/shipped_20k/recipe/seed0 and the runner
# resumes it (about 80 minutes for its 10,000 more episodes alone here); seed 1 trains from the start.
# Past about 13,500 episodes the replay buffer (100,000 transitions) is full and drops its oldest, the burn-in first.
#   kuka_rl experiment config/experiments/shipped_20k.yaml
name: shipped_20k
methods: [recipe]
seeds: [0, 1]
episodes: 20000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
parallel: 2
archive: docs/results/curves/shipped_20k  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
select_last: 30
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
