"""A scripted policy: move the gripper over the object, no rotation.

It is the yardstick that shows a speed-up did not come from changing the task: run on the stock
env and on `KukaGraspEnv` it must reach the same success rate (bench/env_throughput.py).
"""

from __future__ import annotations

import numpy as np

from kuka_rl.task import DV, feature_names

_NAMES = feature_names()
_DX, _DY, _DZ = (_NAMES.index(n) for n in ("object_dx", "object_dy", "object_dz"))


def scripted_action(features: np.ndarray, height_hack: bool = True) -> np.ndarray:
    """Continuous action that closes the x, y gap to the object in as few steps as it can."""
    dx = float(np.clip(features[_DX] / DV, -1.0, 1.0))
    dy = float(np.clip(features[_DY] / DV, -1.0, 1.0))
    if height_hack:
        return np.array([dx, dy, 0.0], dtype=np.float32)
    return np.array([dx, dy, -1.0, 0.0], dtype=np.float32)
