"""Scripted policies: move the gripper over the object; with its footprint, also turn the gripper to it.

The plain controller is the yardstick that shows a speed-up did not come from changing the task: run on
the stock env and on `KukaGraspEnv` it must reach the same success rate (bench/env_throughput.py). The
footprint controller is the burn-in source when the features include the footprint: it centres on the
footprint and turns the gripper square to its long side (its x axis across it), the pose from which the
fingers close on the short side.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from kuka_rl.task import DA, DV, feature_names

_NAMES = feature_names()
_DX, _DY, _DZ = (_NAMES.index(n) for n in ("object_dx", "object_dy", "object_dz"))


def scripted_action(features: np.ndarray, height_hack: bool = True, names: Sequence[str] | None = None,
                    aim: tuple[float, float] = (0.0, 0.0), extra_yaw: float = 0.0) -> np.ndarray:
    """Continuous action that closes the x, y gap to the object in as few steps as it can.

    ``names``: the features' names (default: the base features); with the footprint features the gap
    is to the footprint's centre and the wrist turns the short way to the long side's normal.
    ``aim`` (m) and ``extra_yaw`` (rad) move that target (bench/grasp_ceiling.py's pose search).
    """
    names = _NAMES if names is None else tuple(names)
    rotate = "footprint_dx" in names
    gap_x, gap_y = ("footprint_dx", "footprint_dy") if rotate else ("object_dx", "object_dy")
    dx = float(np.clip((features[names.index(gap_x)] + aim[0]) / DV, -1.0, 1.0))
    dy = float(np.clip((features[names.index(gap_y)] + aim[1]) / DV, -1.0, 1.0))
    da = 0.0
    if rotate:  # the axis features hold 2 (axis - gripper yaw); the target is axis + pi/2, half a turn away
        sin2, cos2 = features[names.index("footprint_axis_sin2")], features[names.index("footprint_axis_cos2")]
        turn = math.atan2(-sin2, -cos2) / 2  # target minus gripper yaw, within +-pi/2
        if extra_yaw:
            turn = (turn + extra_yaw + math.pi / 2) % math.pi - math.pi / 2  # still the short way
        da = float(np.clip(-turn / DA, -1.0, 1.0))  # a positive da turns the gripper's yaw down
    if height_hack:
        return np.array([dx, dy, da], dtype=np.float32)
    return np.array([dx, dy, -1.0, da], dtype=np.float32)
