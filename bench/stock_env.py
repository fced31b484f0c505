"""Run PyBullet's stock `KukaDiverseObjectEnv` without the retired `gym` package.

`pybullet_envs` imports `gym` (and `pkg_resources`) at import time. This shim registers minimal
stand-ins built from Gymnasium and `packaging`, and imports the env module without running
`pybullet_envs/__init__.py` (which registers dozens of gym envs). Bench only: nothing in
`kuka_rl` depends on it.
"""

from __future__ import annotations

import importlib.util
import os
import random
import sys
import types

import gymnasium
import numpy as np
import pybullet as p
from gymnasium import spaces
from gymnasium.utils import seeding
from packaging.version import parse as parse_version

from kuka_rl.task import compose_features


def _install_shims() -> None:
    gym = types.ModuleType("gym")
    gym.__version__ = "0.21.0"
    gym.Env = gymnasium.Env
    gym.spaces = spaces
    utils = types.ModuleType("gym.utils")
    utils.seeding = seeding
    gym.utils = utils
    pkg_resources = types.ModuleType("pkg_resources")
    pkg_resources.parse_version = parse_version
    root = os.path.dirname(importlib.util.find_spec("pybullet_envs").origin)
    package = types.ModuleType("pybullet_envs")
    package.__path__ = [root]
    bullet = types.ModuleType("pybullet_envs.bullet")
    bullet.__path__ = [os.path.join(root, "bullet")]
    for name, module in {
        "gym": gym, "gym.spaces": spaces, "gym.utils": utils, "gym.utils.seeding": seeding,
        "pkg_resources": pkg_resources, "pybullet_envs": package, "pybullet_envs.bullet": bullet,
    }.items():
        sys.modules.setdefault(name, module)


def make_stock_env(**kwargs):
    """The stock env, one object by default (the report's per-object setting)."""
    _install_shims()
    from pybullet_envs.bullet.kuka_diverse_object_gym_env import KukaDiverseObjectEnv

    kwargs.setdefault("numObjects", 1)
    kwargs.setdefault("isDiscrete", False)
    return KukaDiverseObjectEnv(renders=False, **kwargs)


def reset_stock_to_scene(env, drops) -> None:
    """Reset the stock env with given (object_id, position, orientation) drops instead of random ones."""
    from kuka_rl.envs.objects import object_urdf_path

    def objects(num_objects, test):
        return [object_urdf_path(object_id) for object_id, _, _ in drops]

    def place(urdf_list):
        uids = []
        for urdf, (_, position, orientation) in zip(urdf_list, drops, strict=True):
            uids.append(p.loadURDF(urdf, position, orientation))
            for _ in range(500):  # as the stock _randomly_place_objects
                p.stepSimulation()
        return uids

    env._get_random_object, env._randomly_place_objects = objects, place
    try:
        env.reset()
    finally:
        del env._get_random_object, env._randomly_place_objects


def seed_stock_env(seed: int) -> None:
    """The stock env draws from the global `random` and `np.random` generators."""
    random.seed(seed)
    np.random.seed(seed)


def stock_features(env) -> np.ndarray:
    """Our feature vector read off the stock env's bodies, for the scripted policy."""
    kuka = env._kuka
    ee = p.getLinkState(kuka.kukaUid, kuka.kukaEndEffectorIndex)[0]
    gripper_orientation = p.getLinkState(kuka.kukaUid, kuka.kukaGripperIndex)[1]
    obj_pos, obj_orn = p.getBasePositionAndOrientation(env._objectUids[0])
    return compose_features(ee, gripper_orientation, obj_pos, obj_orn, env._env_step, env._maxSteps)
