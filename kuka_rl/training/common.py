"""Pieces the trainer, the evaluator and the burn-in collector share: env, obs layout, burn-in files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from safetensors import SafetensorError
from safetensors.numpy import load as load_numpy_bytes
from safetensors.numpy import save as save_numpy_bytes

from kuka_rl.checkpoint import atomic_write_bytes
from kuka_rl.config import Config, sim_feature_names  # noqa: F401  (callers import it here)
from kuka_rl.envs.physics import wilson_interval  # noqa: F401  (one Wilson interval; evaluation imports it here)
from kuka_rl.replay import goal_conditioned

BURN_IN_FORMAT = "kuka_rl.burn_in"
TRANSITION_KEYS = ("obs", "action", "reward", "next_obs", "done", "object_id")


def make_env(config: Config, objects: str | None = None, physics: str | None = None) -> Any:
    """The ``KukaGraspEnv`` a config describes; ``objects`` and ``physics`` override the config's
    (evaluation: a split's objects, always the exact physics)."""
    from kuka_rl.envs.kuka_grasp_env import KukaGraspEnv  # the simulator only where an env is made

    s = config.sim
    return KukaGraspEnv(
        height_hack=s.height_hack,
        action_type=s.action_type,
        objects=s.objects if objects is None else objects,
        num_objects=s.num_objects,
        include_object_yaw=s.include_object_yaw,
        include_object_footprint=s.include_object_footprint,
        include_object_silhouette=s.include_object_silhouette,
        include_object_height=s.include_object_height,
        include_object_heightmap=s.include_object_heightmap,
        physics=s.physics if physics is None else physics,
    )


def agent_obs(config: Config, obs: np.ndarray, goal_dim: int) -> np.ndarray:
    """What the agent sees: the features, with the real goal (the origin) appended when HER is on."""
    if config.learner.her:
        return goal_conditioned(obs, np.zeros(goal_dim, dtype=np.float32))
    return np.asarray(obs, dtype=np.float32)


def episode_seed(seed: int, episode: int) -> int:
    """A distinct, reproducible env seed per (run seed, episode): resume replays the same sequence."""
    return int(np.random.SeedSequence([int(seed), int(episode)]).generate_state(1)[0])


# ---------------------------------------------------------------------------------- burn-in files


def save_burn_in(path: str | Path, transitions: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    """Transitions (keys ``TRANSITION_KEYS``, features without any HER goal) + JSON metadata, atomically."""
    arrays = {k: np.array(transitions[k], order="C") for k in TRANSITION_KEYS}
    info = {"format": BURN_IN_FORMAT, "meta": json.dumps(meta)}
    atomic_write_bytes(path, save_numpy_bytes(arrays, metadata=info))


def load_burn_in(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"burn-in file {str(path)!r} does not exist")
    data = path.read_bytes()
    try:
        arrays = load_numpy_bytes(data)
        header_len = int.from_bytes(data[:8], "little")
        header = json.loads(data[8 : 8 + header_len])
        info = header.get("__metadata__", {})
    except (SafetensorError, ValueError, UnicodeDecodeError) as error:
        raise ValueError(f"burn-in file {str(path)!r} is corrupt: {error}") from None
    if info.get("format") != BURN_IN_FORMAT or set(arrays) != set(TRANSITION_KEYS):
        raise ValueError(f"{str(path)!r} is not a kuka_rl burn-in file")
    return arrays, json.loads(info["meta"])


def check_burn_in_fits(meta: dict[str, Any], config: Config, feature_names: tuple[str, ...]) -> None:
    """Burn-in transitions must come from the same observation and action layout."""
    want = {"feature_names": list(feature_names), "action_type": config.sim.action_type,
            "height_hack": config.sim.height_hack}
    for key, value in want.items():
        if meta.get(key) != value:
            raise ValueError(
                f"key 'learner_node.burn_in_file': burn-in was collected with {key}={meta.get(key)!r}, "
                f"this run has {value!r}"
            )
