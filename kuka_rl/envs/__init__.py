"""Environments: the Kuka diverse-object grasping task on the Gymnasium API."""

from gymnasium.envs.registration import register, registry

from kuka_rl.envs.features import compose_features, feature_names
from kuka_rl.envs.kuka_grasp_env import KukaGraspEnv
from kuka_rl.envs.objects import DEFAULT_OBJECT_IDS, held_out_ids, resolve_object_ids, train_split_ids

ENV_ID = "KukaGrasp-v0"
if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="kuka_rl.envs.kuka_grasp_env:KukaGraspEnv")

__all__ = [
    "DEFAULT_OBJECT_IDS", "ENV_ID", "KukaGraspEnv", "compose_features", "feature_names",
    "held_out_ids", "resolve_object_ids", "train_split_ids",
]
