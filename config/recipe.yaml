# recipe: the default job (`make run`): TD3 that grasps >= 90 % of the ten default objects and >= 88 % of the
# held-out ones within 1,500 episodes (docs/results.md "The recipe", its ablation and the SB3 comparison).
# On config/base.yaml. Each ingredient, and what removing it costs (docs/results.md):
#   mix          episodes drawn half from the ten default objects, half from the other 890 of the training split
#                (`sim_node.objects: mix`): many shapes for the held-out objects, the ten in half the episodes
#   footprint    the policy sees the object's footprint: the rectangle around its top-down silhouette (centre,
#                long-axis angle, length, width) relative to the gripper, what a top-down camera's segmentation
#                gives a grasp planner; the object's own yaw says nothing about its shape
#   burn-in      5,000 transitions of the scripted controller (kuka_rl/envs/scripted.py: centre the gripper
#                over the footprint, turn square to its long side) seed the replay buffer; no random warm-up
#                (report §4.4, with a scripted source)
#   3-step       n-step returns (Sutton & Barto 2018 §7.1) carry the final grasp reward back faster
#   UTD 4        four gradient steps per environment step (the graph's learner has the idle time)
#   LayerNorm    in the critics (DroQ, Hiraoka et al. 2022): keeps the high update ratio stable
#   fast physics training in the fast profile (docs/environment.md); every evaluation runs the exact physics
#   selection    a policy snapshot every 100 episodes; `kuka_rl select` keeps the best on validation scenes
#   pacing       through the node graph, each actor runs one episode per policy version from the learner,
#                so its episodes come from a current policy as in the in-process trainer
# Not in it: the object's yaw (sin/cos relative to the gripper, the report's own diagnosis of its plateau, §6).
# On top of the footprint it costs success on both object sets (docs/results.md, ablation "with yaw").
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
    method: recipe
    agent: td3
    agent_params:
      noise_sigma: 0.1  # Fujimoto et al. 2018
      critic_layer_norm: true
    episodes: 1500
    batch_size: 256
    warmup_steps: 0
    n_step: 3
    updates_per_step: 4.0
    burn_in_scripted: true
    burn_in_transitions: 5000
    checkpoint_every: 500
    snapshot_every: 100
