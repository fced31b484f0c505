# Two more seeds of the shipped policy's config (config/experiments/shipped_10k.yaml: the recipe with the silhouette
# features for 10,000 episodes, seeds 0 and 1), seeds 2 and 3, the same protocol: each run's best snapshot among its
# last 30 on 100 validation episodes of its own, 200 exact-physics evaluation episodes per object set. The shipped
# rule, applied over the four seeds, keeps the one with the most successes on the ten default objects (evaluation
# seed 0; a tie goes to the lower seed); the held-out objects play no part in the choice.
# Cost: the shipped config's seed 1 trained at 0.42 s an episode beside another run (2026-12-24); on 2026-12-25 the
# VM gave 0.74 s (0.68 alone), about 2 hours of training per run, two at once, then selection and evaluations:
# start it first thing in a session with 2.5 hours free (a first try was stopped at episode 2,700 for lack of time).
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
