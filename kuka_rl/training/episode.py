"""One ``Episode`` type and one ``rollout``: how every part of kuka_rl turns an env and a policy into data.

The trainer, evaluation, burn-in, the demo and ``actor_node`` (through ``kuka_rl.ros.remote_arm.RemoteArm``,
a Gymnasium-style facade over an arm's topics) all call ``rollout``; ``/episodes`` messages carry an
``Episode`` (kuka_rl.ros.messages); the learner stores one (kuka_rl.training.learner). No ROS or PyBullet here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from kuka_rl.task import RELATIVE_FEATURES


class Policy(Protocol):
    """Anything that maps an observation to an action; ``reset()`` (optional) starts an episode's noise."""

    def __call__(self, obs: np.ndarray) -> Any: ...


@dataclass
class Episode:
    """T transitions of one episode, features without any HER goal.

    ``action`` is (T, A) float32: a continuous action, or A = 1 holding a discrete action's index
    (exact in float32). ``final_rel`` is read from the last observation, the state where the
    grasp was decided (what GER and HER use). ``actor_id``/``session``/``seq`` say where a remote
    episode came from ("" / 0 for local ones).
    """

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    done: np.ndarray
    object_id: int
    final_rel: np.ndarray  # (3,) float64: object_dx/dy/dz of next_obs[-1]
    actor_id: str = ""
    seq: int = 0
    session: str = ""

    def __len__(self) -> int:
        return len(self.reward)

    @property
    def success(self) -> bool:
        """The grasp reward of the last transition (the env rewards only a successful grasp)."""
        return bool(len(self.reward) and self.reward[-1] > 0)

    @property
    def stream(self) -> str:
        """One actor process's episode stream: ``actor_id/session`` (a respawned actor starts a new one)."""
        return f"{self.actor_id}/{self.session}"

    def transitions(self, discrete: bool) -> dict[str, np.ndarray]:
        """The replay buffer's fields (discrete actions as int64 indices)."""
        action = self.action[:, 0].astype(np.int64) if discrete else self.action
        return {"obs": self.obs, "action": action, "reward": self.reward, "next_obs": self.next_obs,
                "done": self.done, "object_id": np.full(len(self), self.object_id, dtype=np.int64)}


def final_relative_position(next_obs: np.ndarray, feature_names: tuple[str, ...]) -> np.ndarray:
    """(object_dx, object_dy, object_dz) of the last observation: the one place ``final_rel`` is derived."""
    cols = [feature_names.index(n) for n in RELATIVE_FEATURES]
    return np.asarray(next_obs)[-1, cols].astype(np.float64)


def make_episode(steps: list[tuple[np.ndarray, Any, float, np.ndarray, bool]], object_id: int,
                 feature_names: tuple[str, ...], **source: Any) -> Episode:
    """An ``Episode`` from (obs, action, reward, next_obs, terminated) tuples."""
    obs, action, reward, next_obs, done = zip(*steps, strict=True)
    next_obs_array = np.asarray(next_obs, dtype=np.float32)
    actions = np.asarray([np.asarray(a, dtype=np.float32).reshape(-1) for a in action], dtype=np.float32)
    return Episode(
        obs=np.asarray(obs, dtype=np.float32), action=actions, reward=np.asarray(reward, dtype=np.float32),
        next_obs=next_obs_array, done=np.asarray(done, dtype=np.float32), object_id=int(object_id),
        final_rel=final_relative_position(next_obs_array, feature_names), **source,
    )


def rollout(
    env: Any,
    policy: Policy,
    *,
    seed: int | None = None,
    options: dict[str, Any] | None = None,
    on_step: Callable[[], None] | None = None,
    reset_policy: Callable[[], None] | None = None,
) -> tuple[Episode, dict[str, Any]]:
    """Runs one episode of ``policy`` in ``env`` (a ``KukaGraspEnv`` or a ``RemoteArm``).

    ``on_step`` runs after every env step (the trainer's gradient steps), ``reset_policy`` after the
    reset (exploration noise). Returns the episode and the final step's info.
    """
    obs, info = env.reset(seed=seed, options=options)
    object_id = int(info["object_id"])
    if reset_policy is not None:
        reset_policy()
    steps: list[tuple[np.ndarray, Any, float, np.ndarray, bool]] = []
    done = False
    while not done:
        action = policy(obs)
        next_obs, reward, terminated, truncated, info = env.step(action)
        steps.append((obs, action, float(reward), next_obs, bool(terminated)))
        done = terminated or truncated
        obs = next_obs
        if on_step is not None:
            on_step()
    return make_episode(steps, object_id, tuple(env.feature_names)), info
