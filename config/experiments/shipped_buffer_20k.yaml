# A candidate for the shipped policy (docs/results.md "The shipped policy"): config/experiments/shipped_20k.yaml with a
# replay buffer three times larger (300,000 transitions instead of 100,000). At 100,000 the buffer is full after about
# 13,500 episodes and drops its oldest transitions, the scripted burn-in first, which is where both 20,000-episode
# runs stop improving; at 300,000 a 20,000-episode run (about 145,000 transitions with the burn-in) keeps every one.
# Seed 0. From the start it is the shipped run (config/experiments/shipped_10k.yaml's seed 0) until the smaller buffer
# would be full, so the run here continues the shipped run's 10,000-episode folder (75,123 transitions stored, the
# buffer grown exactly): copy runs/experiments/shipped_10k/recipe/seed0 to runs/experiments/shipped_buffer_20k/recipe/
# seed0, `kuka_rl train --resume --out runs/experiments/shipped_buffer_20k/recipe/seed0 --episodes 10000 --set
# learner_node.buffer_capacity=300000` (about 1.5 hours alone on this 2-core VM), then the runner selects and evaluates.
#   kuka_rl experiment config/experiments/shipped_buffer_20k.yaml     (from the start: about 2.5 hours; resumable)
name: shipped_buffer_20k
methods: [recipe]
seeds: [0]
episodes: 20000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
  learner_node.buffer_capacity: 300000
parallel: 1
archive: docs/results/curves/shipped_buffer_20k  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
select_last: 30
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
