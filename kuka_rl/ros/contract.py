"""The topic and service contract of the node graph, as data (docs/interfaces.md is its table).

Standard message types only. Names without a leading slash are relative: each sim/actor pair runs in
its own namespace (``/arm0/joint_states``, ``/arm1/joint_states``, ...) and several pairs feed one
learner on the global topics. This module imports no ROS package: the launcher, the topic tools and
the docs can read it anywhere.

Lock-step (sim_node <-> actor_node): every message sim_node publishes in answer to a command
(``ee_cmd``) or a reset (``reset_episode``) carries ``header.stamp`` = that command's stamp (for a
reset: the stamp the service response names). A command whose stamp is not newer than the last
accepted one (or the episode's reset stamp) is refused (stale or duplicate), one stamped further
ahead of the sim's clock than ``sim_node.future_tolerance_s`` too, both counted in
``episode_status.commands_refused``: every stamp check has a lower and an upper bound.

Size: every subscriber checks a message's serialized size before it deserializes or parses it
(``MAX_BYTES`` for the fixed-size topics; ``/episodes`` and ``/policy_weights`` are bounded by
what the receiver's config can produce, ``kuka_rl.ros.messages``).

Commands (``ee_cmd``, geometry_msgs/TwistStamped, frame ``world``, MoveIt Servo's input type):
``twist.linear`` is the end-effector velocity (m/s) and ``twist.angular.z`` the wrist yaw rate
(rad/s), each held for one action period (``ACTION_PERIOD_S`` = 80/240 s). sim_node turns it into
the env's continuous action ``displacement / DV`` (``yaw / DA``), clipped to [-1, 1], in the dtype the
in-process trainer feeds the env (float32 from a continuous agent: the round trip is bit-exact;
float64 for a discrete config). With the height hack the env lowers the gripper by DV per action
on its own: ``linear.z`` is then ignored (actor_node sends ``-DV / ACTION_PERIOD_S``, the motion
that really happens). A discrete policy
(DDQN) sends the continuous vector of its action index (``kuka_rl.task.discrete_to_continuous``): the env's
discrete table is rows of -1/0/+1 in units of DV and DA, so this is exact.

Footprint (``object_footprint``, geometry_msgs/PolygonStamped, only with ``sim_node.include_object_footprint``):
the rectangle a top-down perception fits around the object's silhouette (``kuka_rl.task.footprint_rectangle``),
4 corners in frame ``world``, long side first; one more answer per command/reset, stamped like the others.
Their z is the world z of the object's highest point (what a top-down depth camera sees; the highest corner's z
counts), read only with ``sim_node.include_object_height``.
Point32 is float32, as the env's corners are: the actor composes the env's features bit for bit.

Silhouette (``object_silhouette``, geometry_msgs/PolygonStamped, only with ``sim_node.include_object_silhouette``,
which needs the footprint): the convex hull of the object's top-down silhouette (``kuka_rl.task.convex_hull``),
up to ``MAX_SILHOUETTE_POINTS`` points in frame ``world``; one more answer, stamped like the others.

Cloud (``object_cloud``, sensor_msgs/PointCloud2, only with ``sim_node.include_object_heightmap``, which needs the
footprint): the object's top surface as a depth camera with segmentation sees it, 0 to ``MAX_CLOUD_POINTS`` points
x, y, z (FLOAT32 at offsets 0, 4, 8, little-endian) in frame ``world``; the actor bins them on the footprint
(``kuka_rl.task.heightmap_features``). One more answer, stamped like the others.
"""

from __future__ import annotations

from dataclasses import dataclass

from kuka_rl.task import ACTION_PERIOD_S, DA, DV, MAX_STEPS

WORLD_FRAME = "world"
MAX_EPISODE_STEPS = MAX_STEPS
MAX_TOP_Z_M = 5.0  # a footprint's height further than this from the world origin is refused
MAX_SILHOUETTE_POINTS = 256  # a mesh's hull here has at most 33; a camera's outline may be finer
MAX_CLOUD_POINTS = 4096  # the simulator's rays give at most about 2,000; a camera may sample finer
LINEAR_SPEED_PER_UNIT = DV / ACTION_PERIOD_S  # m/s of a unit action (0.18 m/s)
YAW_RATE_PER_UNIT = DA / ACTION_PERIOD_S  # rad/s of a unit action (0.75 rad/s)

# ---- names (relative = inside the sim/actor pair's namespace) ----
JOINT_STATES = "joint_states"
GRIPPER_POSE = "gripper_pose"
OBJECT_POSE = "object_pose"
OBJECT_FOOTPRINT = "object_footprint"  # only with sim_node.include_object_footprint
OBJECT_SILHOUETTE = "object_silhouette"  # only with sim_node.include_object_silhouette
OBJECT_CLOUD = "object_cloud"  # only with sim_node.include_object_heightmap
EPISODE_STATUS = "episode_status"
EE_CMD = "ee_cmd"
RESET_EPISODE = "reset_episode"
ACTOR_STATUS = "actor_status"
CLOCK = "/clock"
EPISODES = "/episodes"
POLICY_WEIGHTS = "/policy_weights"
EPISODE_ACKS = "/episode_acks"
LEARNER_METRICS = "/learner/metrics"
LEARNER_SAVE = "~/save"  # /learner_node/save for the default node name

#: Exit code of a node that asks its supervisor to restart its whole sim/actor pair (EX_TEMPFAIL):
#: actor_node with ``exit_on_stall`` when no episode finished for ``actor_node.stall_timeout_s``.
EXIT_STALLED = 75

#: Largest serialized message (bytes) a subscriber accepts on each fixed-size topic; what is bigger is
#: rejected (``oversize``) before it is deserialized (a 60,000-entry DiagnosticArray would cost the time to
#: build 60,000 Python objects); well above what the nodes send (every test in tests/ros runs with them).
MAX_BYTES = {
    JOINT_STATES: 16_384,
    GRIPPER_POSE: 4096,
    OBJECT_POSE: 4096,
    OBJECT_FOOTPRINT: 4096,
    OBJECT_SILHOUETTE: 4096,
    OBJECT_CLOUD: 65_536,
    EPISODE_STATUS: 16_384,
    EE_CMD: 4096,
}

#: DiagnosticStatus.name of each status message.
EPISODE_STATUS_NAME = "episode"
ACTOR_STATUS_NAME = "actor"
LEARNER_STATUS_NAME = "learner"

#: Keys of the one DiagnosticStatus in ``episode_status`` (values are strings).
EPISODE_STATUS_KEYS = (
    "episode", "step", "reward", "done", "grasp_success", "object_id",
    "commands_accepted", "commands_refused", "commands_malformed", "resets",
)
#: Keys of ``/learner/metrics``.
LEARNER_METRICS_KEYS = (
    "episodes_received", "episodes_rejected", "rejected_by_reason", "episodes_missing", "success_rate",
    "buffer_size", "env_steps", "updates", "updates_per_s", "critic_loss", "actor_loss", "weights_version",
    "actors", "training_errors", "session", "streams",
)


def progress_line(metrics: dict, budget: int) -> str:
    """learner_node's progress log line from its ``/learner/metrics`` (what `make run` shows every 10 s)."""
    return (f"progress: {metrics['episodes_received']}/{budget} episodes, success rate {metrics['success_rate']:.2f}, "
            f"{metrics['updates']} updates ({metrics['updates_per_s']:.1f}/s), buffer {metrics['buffer_size']}, "
            f"rejected {metrics['episodes_rejected']}")


#: Keys of ``actor_status``.
ACTOR_STATUS_KEYS = (
    "actor_id", "session", "episodes_sent", "episodes_resent", "episodes_acked", "episodes_unacked",
    "episodes_lost", "next_seq", "episodes_dropped", "steps", "success_rate", "weights_version",
    "weights_session", "weights_rejected", "weights_rejected_by_reason", "sim_timeouts", "messages_rejected",
    "probe_action", "initial_probe_action", "state", "stalled", "seconds_since_episode",
)


@dataclass(frozen=True)
class Endpoint:
    name: str
    type: str  # package/msg/Type or package/srv/Type
    kind: str  # "topic" or "service"
    publishers: tuple[str, ...]  # servers for services
    subscribers: tuple[str, ...]  # clients for services
    qos: str  # key of kuka_rl.ros.qos.PROFILES ("" for services)
    rate: str
    carries: str


CONTRACT: tuple[Endpoint, ...] = (
    Endpoint(JOINT_STATES, "sensor_msgs/msg/JointState", "topic", ("sim_node",), ("actor_node",), "state",
             "one per command/reset", "name (parameter joint_names), position rad (gripper fingers: rad), "
             "stamp = the answered command's; arm state when the answer is published"),
    Endpoint(GRIPPER_POSE, "geometry_msgs/msg/PoseStamped", "topic", ("sim_node",), ("actor_node",), "state",
             "one per command/reset", "frame world, m: end-effector (iiwa link 7 flange) position + gripper "
             "link orientation, at the observation (before a scripted grasp)"),
    Endpoint(OBJECT_POSE, "geometry_msgs/msg/PoseStamped", "topic", ("sim_node",), ("actor_node",), "state",
             "one per command/reset", "frame world, m: target object base pose (task level: perception)"),
    Endpoint(OBJECT_FOOTPRINT, "geometry_msgs/msg/PolygonStamped", "topic", ("sim_node",), ("actor_node",), "state",
             "one per command/reset (with sim_node.include_object_footprint)", "frame world, m: the 4 corners of "
             "the object's footprint rectangle in order (long side first), z = the object's highest point "
             "(read with sim_node.include_object_height), stamp = the answered command's (task level: perception)"),
    Endpoint(OBJECT_SILHOUETTE, "geometry_msgs/msg/PolygonStamped", "topic", ("sim_node",), ("actor_node",),
             "state", "one per command/reset (with sim_node.include_object_silhouette)", "frame world, m: the "
             f"convex hull of the object's top-down silhouette, 1-{MAX_SILHOUETTE_POINTS} points, stamp = the "
             "answered command's (task level: perception)"),
    Endpoint(OBJECT_CLOUD, "sensor_msgs/msg/PointCloud2", "topic", ("sim_node",), ("actor_node",), "state",
             "one per command/reset (with sim_node.include_object_heightmap)", "frame world, m: the object's "
             f"top-surface points, x y z FLOAT32 little-endian, 0-{MAX_CLOUD_POINTS} points, stamp = the answered "
             "command's (task level: perception)"),
    Endpoint(EPISODE_STATUS, "diagnostic_msgs/msg/DiagnosticArray", "topic", ("sim_node",), ("actor_node",),
             "state", "one per command/reset", "one DiagnosticStatus 'episode' with key/values "
             + ", ".join(EPISODE_STATUS_KEYS) + " (task level: success detector)"),
    Endpoint(EE_CMD, "geometry_msgs/msg/TwistStamped", "topic", ("actor_node",), ("sim_node",), "command",
             "one per step", "frame world: linear m/s, angular.z rad/s, held for 80/240 s"),
    Endpoint(RESET_EPISODE, "std_srvs/srv/Trigger", "service", ("sim_node",), ("actor_node",), "",
             "one per episode", "response.message = JSON {object_id, episode, stamp: {sec, nanosec}}"),
    Endpoint(CLOCK, "rosgraph_msgs/msg/Clock", "topic", ("sim_node",), ("any",), "clock",
             "one per command/reset", "sim time = physics steps x 1/240 s (nominal: skipped futile grasp "
             "steps count)"),
    Endpoint(ACTOR_STATUS, "diagnostic_msgs/msg/DiagnosticArray", "topic", ("actor_node",), ("tools",), "status",
             "1 Hz + per episode", "one DiagnosticStatus 'actor': " + ", ".join(ACTOR_STATUS_KEYS)),
    Endpoint(EPISODES, "std_msgs/msg/Float32MultiArray", "topic", ("actor_node",), ("learner_node",), "episodes",
             "one per episode", "rows = transitions: obs, action, reward, next_obs, done, object_id, "
             "final_rel_x/y/z; dim labels carry actor id, session, sequence number and field sizes; with a run "
             "key a third dim 'hmac-sha256=<hex>'"),
    Endpoint(POLICY_WEIGHTS, "std_msgs/msg/UInt8MultiArray", "topic", ("learner_node",), ("actor_node",),
             "latched", "every weights_every updates", "safetensors bytes of Agent.policy_state_dict(); "
             "layout.dim[0].label = 'version=N session=<hex> stamp=<ns>'; with a run key a second dim "
             "'hmac-sha256=<hex>'"),
    Endpoint(EPISODE_ACKS, "std_msgs/msg/UInt8MultiArray", "topic", ("learner_node",), ("actor_node",), "acks",
             "per stream every ack_period_s after new episodes, all every 5 s, done at the end",
             "the seqs stored (or refused for their content) per actor stream as [start, end) int64 pairs; "
             "label 'acks learner=<hex> stream=<actor/session> (or *) done=<0 or 1> stamp=<ns>'; with a run key "
             "a second dim 'hmac-sha256=<hex>'"),
    Endpoint(LEARNER_METRICS, "diagnostic_msgs/msg/DiagnosticArray", "topic", ("learner_node",), ("tools",),
             "status", "metrics_period_s", "one DiagnosticStatus 'learner': " + ", ".join(LEARNER_METRICS_KEYS)),
    Endpoint(LEARNER_SAVE, "std_srvs/srv/Trigger", "service", ("learner_node",), ("user",), "",
             "on demand", "writes a checkpoint; response.message = its path"),
)


def markdown_table() -> str:
    """The contract as the docs/interfaces.md table (name, type, direction, QoS, rate, carries)."""
    from kuka_rl.ros.qos import describe  # imports rclpy

    rows = ["| name | type | publisher / server | subscriber / client | QoS | rate | carries |",
            "|---|---|---|---|---|---|---|"]
    for e in CONTRACT:
        q = describe(e.qos) if e.qos else "service"
        rows.append(f"| `{e.name}` | {e.type} | {', '.join(e.publishers)} | {', '.join(e.subscribers)} | {q} | "
                    f"{e.rate} | {e.carries} |")
    return "\n".join(rows)
