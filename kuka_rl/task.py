"""The grasping task as data: what the env, the ROS contract, the actor and the replay layout all read.

Nothing here imports PyBullet or ROS, so a real-robot driver, ``actor_node`` and the learner see the
task without a simulator. ``KukaGraspEnv`` (kuka_rl/envs) simulates it; ``kuka_rl.ros.contract``
maps it onto topics.

Control: an action is held for ``ACTION_REPEAT`` physics steps of ``TIME_STEP`` (``ACTION_PERIOD_S``
= 1/3 s), at most ``MAX_STEPS`` actions per episode. A continuous action is (dx, dy, [dz,] da) in
[-1, 1], in units of ``DV`` metres and ``DA`` radians (3-D with the height hack, which lowers the
gripper by DV per action on its own; 4-D without). A discrete action indexes ``discrete_actions``:
rows of -1/0/+1 in the same units (the stock env's tables).

Features (all float32, world frame, metres and radians):

=================  =====  ==========================================================================
name               unit   meaning
=================  =====  ==========================================================================
gripper_x/y/z      m      end-effector link (iiwa link 7 flange, the IK target) position
gripper_yaw        rad    heading of the gripper link's x axis in the world xy plane, in (-pi, pi]
object_dx/dy/dz    m      target object base position minus end-effector position
object_yaw_sin/cos  -     (optional) sin/cos of object yaw minus gripper yaw; the report lacked it
steps_left         -      (max_steps - steps taken) / max_steps, in [0, 1]; makes the horizon visible
=================  =====  ==========================================================================
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

# ---- control (the stock env's values: pybullet 3.2.7 kuka_diverse_object_gym_env.py) ----
TIME_STEP = 1.0 / 240.0
ACTION_REPEAT = 80
ACTION_PERIOD_S = ACTION_REPEAT * TIME_STEP
MAX_STEPS = 8
DV = 0.06  # metres per unit action
DA = 0.25  # wrist rotation per unit action, rad
GRASP_HEIGHT = 0.1  # the scripted grasp starts once the end effector is at z <= this
LIFT_SUCCESS_HEIGHT = 0.2  # reward 1 when an object ends above this
DROP_SPREAD = 0.3  # objects are dropped at x = 0.4 + 0.3u, y = 0.3(u - 0.5), yaw = pi/2 + 0.3 pi u

# ---- discrete actions: (dx, dy, [dz,] da) in units of DV and DA ----
_DISCRETE_HACK = ((0, 0, 0), (-1, 0, 0), (1, 0, 0), (0, -1, 0), (0, 1, 0), (0, 0, -1), (0, 0, 1))
_DISCRETE_NO_HACK = (
    (0, 0, 0, 0), (-1, 0, 0, 0), (1, 0, 0, 0), (0, -1, 0, 0), (0, 1, 0, 0),
    (0, 0, -1, 0), (0, 0, 1, 0), (0, 0, 0, -1), (0, 0, 0, 1),
)


def discrete_actions(height_hack: bool) -> tuple[tuple[int, ...], ...]:
    """The stock env's discrete action table (7 rows with the height hack, 9 without)."""
    return _DISCRETE_HACK if height_hack else _DISCRETE_NO_HACK


def continuous_action_dim(height_hack: bool) -> int:
    return 3 if height_hack else 4


def discrete_to_continuous(index: int, height_hack: bool) -> tuple[float, ...]:
    """The continuous action equal to discrete action ``index`` (exact: the table is in units of DV, DA)."""
    table = discrete_actions(height_hack)
    if isinstance(index, bool) or not isinstance(index, int | np.integer) or not 0 <= int(index) < len(table):
        raise ValueError(f"discrete action {index!r} out of range 0..{len(table) - 1}")
    return tuple(float(v) for v in table[int(index)])


# ---- features ----
BASE_FEATURES = (
    "gripper_x", "gripper_y", "gripper_z", "gripper_yaw", "object_dx", "object_dy", "object_dz",
)
YAW_FEATURES = ("object_yaw_sin", "object_yaw_cos")
TIME_FEATURES = ("steps_left",)
RELATIVE_FEATURES = ("object_dx", "object_dy", "object_dz")
#: Observation-space bounds per feature; positions get a wide +-5 m box.
FEATURE_RANGES: dict[str, tuple[float, float]] = {
    **{name: (-5.0, 5.0) for name in BASE_FEATURES},
    "gripper_yaw": (-math.pi, math.pi),
    "object_yaw_sin": (-1.0, 1.0),
    "object_yaw_cos": (-1.0, 1.0),
    "steps_left": (0.0, 1.0),
}


def feature_names(include_object_yaw: bool = False) -> tuple[str, ...]:
    return BASE_FEATURES + (YAW_FEATURES if include_object_yaw else ()) + TIME_FEATURES


def feature_bounds(names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 arrays of the features ``names`` (the env's observation space)."""
    low = np.array([FEATURE_RANGES[n][0] for n in names], dtype=np.float32)
    high = np.array([FEATURE_RANGES[n][1] for n in names], dtype=np.float32)
    return low, high


def relative_columns(names: Sequence[str]) -> list[int]:
    """Columns of (object_dx, object_dy, object_dz): the final relative position GER and HER read."""
    return [list(names).index(n) for n in RELATIVE_FEATURES]


def yaw_from_quaternion(quaternion: Sequence[float]) -> float:
    """Heading of the body x axis projected on the world xy plane.

    Euler angles flip for a gripper pointing down; the projected heading does not.
    """
    x, y, z, w = quaternion
    r00 = 1.0 - 2.0 * (y * y + z * z)
    r10 = 2.0 * (x * y + z * w)
    return math.atan2(r10, r00)


def wrap_angle(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


def compose_features(
    gripper_position: Sequence[float],
    gripper_orientation: Sequence[float],
    object_position: Sequence[float],
    object_orientation: Sequence[float],
    steps_taken: int,
    max_steps: int,
    include_object_yaw: bool = False,
) -> np.ndarray:
    """The feature vector of `feature_names(include_object_yaw)`, as float32.

    Written once: ``KukaGraspEnv`` calls it with PyBullet's poses, ``actor_node`` with the poses of
    the arm's messages, so in-process and ROS training see identical observations.
    """
    gripper_yaw = yaw_from_quaternion(gripper_orientation)
    values = [
        gripper_position[0], gripper_position[1], gripper_position[2], gripper_yaw,
        object_position[0] - gripper_position[0],
        object_position[1] - gripper_position[1],
        object_position[2] - gripper_position[2],
    ]
    if include_object_yaw:
        relative_yaw = wrap_angle(yaw_from_quaternion(object_orientation) - gripper_yaw)
        values += [math.sin(relative_yaw), math.cos(relative_yaw)]
    values.append((max_steps - steps_taken) / max_steps)
    return np.asarray(values, dtype=np.float32)
