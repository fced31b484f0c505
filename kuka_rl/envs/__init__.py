"""Environments: the Kuka diverse-object grasping task (kuka_rl.task) simulated in PyBullet, on the Gymnasium API.

``KukaGraspEnv`` is imported on first use, so ``kuka_rl.envs.objects`` (the object catalogue, which a
real-robot graph needs too) does not load PyBullet.
"""

from typing import Any

from gymnasium.envs.registration import register, registry

from kuka_rl.envs.objects import DEFAULT_OBJECT_IDS, held_out_ids, resolve_object_ids, train_split_ids
from kuka_rl.task import compose_features, feature_names

ENV_ID = "KukaGrasp-v0"
if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="kuka_rl.envs.kuka_grasp_env:KukaGraspEnv")


def __getattr__(name: str) -> Any:
    if name == "KukaGraspEnv":
        from kuka_rl.envs.kuka_grasp_env import KukaGraspEnv

        return KukaGraspEnv
    raise AttributeError(f"module 'kuka_rl.envs' has no attribute {name!r}")


__all__ = [
    "DEFAULT_OBJECT_IDS", "ENV_ID", "KukaGraspEnv", "compose_features", "feature_names",
    "held_out_ids", "resolve_object_ids", "train_split_ids",
]
