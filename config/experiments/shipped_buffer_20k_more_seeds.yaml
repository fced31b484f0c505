# config/experiments/shipped_buffer_20k.yaml (20,000 episodes with a 300,000-transition replay buffer) on seeds 2
# and 3: those of config/experiments/shipped_10k_more_seeds.yaml continued from their 10,000-episode folders, whose
# weights, critics and replay buffers (about 75,000 transitions each, the buffer grown exactly) this VM still held
# when the shipped run's did not. At 100,000 transitions both 20,000-episode runs (config/experiments/shipped_20k.yaml)
# stopped improving about where the buffer filled (episode 13,500); at 300,000 nothing is dropped.
# What ran (2026-12-25, this 2-core VM, two at once): copy runs/experiments/shipped_10k_more_seeds/recipe/seedS to
# runs/experiments/shipped_buffer_20k_more_seeds/recipe/seedS (without its eval_*, selection and selected_policy
# files), `kuka_rl train --resume --out runs/experiments/shipped_buffer_20k_more_seeds/recipe/seedS --episodes 10000
# --set learner_node.buffer_capacity=300000` (7,321 / 7,316 s for the 10,000 episodes, two at once), then the runner
# below selects (the best of the last 30 snapshots on 100 validation episodes) and evaluates (200 exact-physics episodes
# per object set). From the start, the same command trains both seeds for 20,000 episodes (about 4 hours per run
# here, two at once; resumable).
# Result (2026-12-25): neither meets the goal; held-out level with the same seeds at 10,000 episodes (1098 against 1099
# of 1200 on evaluation seeds 0-2), the ten default objects 19 of 1200 up (docs/results.md, "Nor does a replay buffer
# three times larger").
#   kuka_rl experiment config/experiments/shipped_buffer_20k_more_seeds.yaml
name: shipped_buffer_20k_more_seeds
methods: [recipe]
seeds: [2, 3]
episodes: 20000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
  learner_node.buffer_capacity: 300000
parallel: 2
archive: docs/results/curves/shipped_buffer_20k_more_seeds  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
select_last: 30
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
