"""The feature observation, written once for the in-process env and the ROS actor node.

Both `KukaGraspEnv` and `actor_node` call `compose_features` with poses (from PyBullet or from
messages), so in-process and ROS training see identical observations.

Fields (all float32, world frame, metres and radians):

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

BASE_FEATURES = (
    "gripper_x", "gripper_y", "gripper_z", "gripper_yaw", "object_dx", "object_dy", "object_dz",
)
YAW_FEATURES = ("object_yaw_sin", "object_yaw_cos")
TIME_FEATURES = ("steps_left",)


def feature_names(include_object_yaw: bool = False) -> tuple[str, ...]:
    return BASE_FEATURES + (YAW_FEATURES if include_object_yaw else ()) + TIME_FEATURES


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
    """The feature vector of `feature_names(include_object_yaw)`, as float32."""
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
