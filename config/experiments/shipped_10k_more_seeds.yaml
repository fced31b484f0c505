# Two more seeds of the shipped policy's config (config/experiments/shipped_10k.yaml: the recipe with the silhouette
# features for 10,000 episodes, seeds 0 and 1), seeds 2 and 3, the same protocol: each run's best snapshot among its
# last 30 on 100 validation episodes of its own, 200 exact-physics evaluation episodes per object set. The shipped
# rule, applied over the four seeds, keeps the one with the most successes on the ten default objects (evaluation
# seed 0; a tie goes to the lower seed); the held-out objects play no part in the choice.
# Cost on this 2-core VM, two at once: 0.65-0.74 s an episode per run on 2026-12-25 (0.42 s on 2026-12-24), about
# 2 hours of training per run, then about 9 minutes of selection and 5 of evaluations. Stopped with SIGINT, it keeps
# each run's checkpoint; rerunning the same command resumes (done once here, at episodes 2,827 and 2,732).
# Result (2026-12-25): the rule keeps seed 0, the shipped policy; neither new seed meets the goal
# (docs/results.md, "Two more seeds at 10,000 episodes").
# Run:
#   kuka_rl experiment config/experiments/shipped_10k_more_seeds.yaml
name: shipped_10k_more_seeds
methods: [recipe]
seeds: [2, 3]
episodes: 10000
overrides:
  learner_node.tensorboard: false
  sim_node.include_object_silhouette: true
parallel: 2
archive: docs/results/curves/shipped_10k_more_seeds  # each finished run's curves and evaluations, committed
eval_episodes: 200
eval_splits: [default, test, train]
select_episodes: 100
select_last: 30
reference:
  recipe: ">= 96 % ten default objects, >= 93 % held-out (issue goal)"
