# recipe_sac: the recipe (config/recipe.yaml, every ingredient and why) with SAC (Haarnoja et al. 2018) in place of
# TD3: its own exploration (a learned Gaussian with automatic entropy tuning) instead of sigma = 0.1 noise, the same
# critic LayerNorm, 3-step returns, 4 updates per step, scripted burn-in, footprint and mix. Why try it: at 10,000
# episodes plain SAC grasps as many held-out objects as training ones, TD3 fewer (docs/results.md, the beyond-report
# set). The SAC target's entropy term covers the bootstrap state only: the n-step sum holds the rewards alone.
# init_alpha 0.01, not SAC's 1.0: at 1.0 the entropy bonus outweighs the grasp reward of 1 and the policy leaves the
# burnt-in behaviour (2026-12-24, config/experiments/shipped_sac.yaml's settings with 1.0: 10/170 and 13/170 training
# successes on seeds 0 and 1, alpha still 0.22, against the TD3 recipe's 51 % in its first 100); automatic tuning goes
# on from 0.01. Rerun:  kuka_rl train --config config/recipe_sac.yaml --out runs/alpha1/seed0 --episodes 170 --seed 0
#   --set sim_node.include_object_silhouette=true
#   --set 'learner_node.agent_params={hidden_sizes: [400, 300], critic_layer_norm: true, init_alpha: 1.0}'
sim_node:
  ros__parameters:
    objects: mix
    include_object_footprint: true
    physics: fast
actor_node:
  ros__parameters:
    episodes_per_weights: 1
learner_node:
  ros__parameters:
    method: recipe_sac
    agent: sac
    agent_params:
      critic_layer_norm: true
      init_alpha: 0.01
    episodes: 1500
    batch_size: 256
    warmup_steps: 0
    n_step: 3
    updates_per_step: 4.0
    burn_in_scripted: true
    burn_in_transitions: 5000
    checkpoint_every: 500
    snapshot_every: 100
