"""Hindsight experience replay (Andrychowicz et al. 2017) for the Kuka grasping env, in pure numpy.

Goals in this env (report §4.3):

- The features include ``object_dx``, ``object_dy``, ``object_dz``: object position minus gripper position,
  in metres. The *achieved goal* of a state is its (dx, dy) with the height hack on (the gripper descends on
  its own, so height is not the agent's to choose) and (dx, dy, dz) with it off; see ``goal_feature_names``.
- A *goal* g is the desired object position relative to the gripper at the grasp (final) state.
- The *real goal* is the origin (object centred under the gripper) unless one is supplied, e.g. the GER
  mean (mu_x, mu_y) of the object, which is where successful grasps actually end (report §4.5, Fig. 2b).
- A goal-conditioned observation is the observation with g appended: ``concat(obs, g)``.

Episode layout taken by ``relabel_episode``: T transitions (s_t, a_t, r_t, s_{t+1}, done_t), t = 0..T-1,
and ``achieved_goals`` of the T + 1 states s_0..s_T (s_T is the terminal state, ``next_obs[-1]``).

Strategies:

- ``"final"`` (report §4.3): one fake goal per episode, the terminal state's achieved goal ag(s_T).
- ``"future"`` (Andrychowicz et al., best with k = 4): for each transition t, k goals drawn uniformly from
  the achieved goals of the states reached from it on, ag(s_{t+1})..ag(s_T).

A relabelled transition gets reward 1 when its next state's achieved goal is within ``tolerance``
(Euclidean, metres) of its goal, else 0; so under "final" the last transition always gets 1. With
``only_failed=True`` (the report's modification) episodes with non-zero total reward are not relabelled.
"""

from __future__ import annotations

import numpy as np

GOAL_FEATURES_HEIGHT_HACK: tuple[str, ...] = ("object_dx", "object_dy")
GOAL_FEATURES_3D: tuple[str, ...] = ("object_dx", "object_dy", "object_dz")


def goal_feature_names(height_hack: bool = True) -> tuple[str, ...]:
    """Feature names that make up the achieved goal: (dx, dy) with the height hack, (dx, dy, dz) without."""
    return GOAL_FEATURES_HEIGHT_HACK if height_hack else GOAL_FEATURES_3D


def goal_conditioned(obs: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """``concat(obs, goal)`` along the last axis; ``goal`` is one (g,) goal or one per row (n, g)."""
    obs = np.asarray(obs, dtype=np.float32)
    goal = np.asarray(goal, dtype=np.float32)
    if goal.ndim == 1:
        goal = np.broadcast_to(goal, (*obs.shape[:-1], goal.shape[0]))
    if goal.shape[:-1] != obs.shape[:-1]:
        raise ValueError(f"goal_conditioned: goal shape {goal.shape} does not match obs shape {obs.shape}")
    return np.concatenate([obs, goal], axis=-1)


def episode_achieved_goals(obs: np.ndarray, next_obs: np.ndarray, goal_columns: list[int]) -> np.ndarray:
    """Achieved goals of s_0..s_T (shape (T + 1, g)) from the feature columns holding dx, dy[, dz]."""
    obs, next_obs = np.asarray(obs), np.asarray(next_obs)
    if obs.ndim != 2 or next_obs.shape != obs.shape or obs.shape[0] == 0:
        raise ValueError(
            f"episode_achieved_goals: obs {obs.shape} and next_obs {next_obs.shape} must both be (T, d)"
        )
    cols = list(goal_columns)
    return np.concatenate([obs[:, cols], next_obs[-1:, cols]], axis=0).astype(np.float32)


def relabel_episode(
    obs: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    next_obs: np.ndarray,
    dones: np.ndarray,
    achieved_goals: np.ndarray,
    real_goal: np.ndarray | None = None,
    strategy: str = "final",
    k: int = 4,
    only_failed: bool = True,
    tolerance: float = 0.01,
    rng: np.random.Generator | None = None,
    object_ids: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Goal-conditioned transitions of one episode: the T originals (real goal, env rewards) first, then
    the relabelled copies (T for "final", T * k for "future", transition t's k copies adjacent).

    The keys match ``ReplayBuffer.add_batch``: obs, action, reward, next_obs, done (+ object_id if given).
    ``real_goal`` defaults to the origin. ``k`` is used by "future" only.
    """
    obs = np.asarray(obs, dtype=np.float32)
    next_obs = np.asarray(next_obs, dtype=np.float32)
    actions = np.asarray(actions)
    rewards = np.asarray(rewards, dtype=np.float32)
    dones = np.asarray(dones, dtype=np.float32)
    ag = np.asarray(achieved_goals, dtype=np.float32)

    if obs.ndim != 2 or obs.shape[0] == 0:
        raise ValueError(f"relabel_episode: obs must be (T, d) with T >= 1, got {obs.shape}")
    t_len = obs.shape[0]
    for name, arr in (("actions", actions), ("rewards", rewards), ("dones", dones)):
        if arr.ndim == 0 or arr.shape[0] != t_len:
            raise ValueError(f"relabel_episode: {name} has shape {arr.shape}, expected leading dim {t_len}")
    if rewards.shape != (t_len,) or dones.shape != (t_len,):
        raise ValueError(
            f"relabel_episode: rewards {rewards.shape} and dones {dones.shape} must be ({t_len},)"
        )
    if next_obs.shape != obs.shape:
        raise ValueError(f"relabel_episode: next_obs has shape {next_obs.shape}, expected {obs.shape}")
    if ag.ndim != 2 or ag.shape[0] != t_len + 1:
        raise ValueError(
            f"relabel_episode: achieved_goals must be (T + 1, g) = ({t_len + 1}, g) for states s_0..s_T, "
            f"got {ag.shape}"
        )
    g_dim = ag.shape[1]
    goal = np.zeros(g_dim, dtype=np.float32) if real_goal is None else np.asarray(real_goal, np.float32)
    if goal.shape != (g_dim,):
        raise ValueError(f"relabel_episode: real_goal has shape {goal.shape}, expected ({g_dim},)")
    if strategy not in ("final", "future"):
        raise ValueError(f"relabel_episode: strategy must be 'final' or 'future', got {strategy!r}")
    if strategy == "future" and int(k) < 1:
        raise ValueError(f"relabel_episode: k must be >= 1 for 'future', got {k}")
    if not tolerance >= 0:
        raise ValueError(f"relabel_episode: tolerance must be >= 0, got {tolerance}")
    ids = None
    if object_ids is not None:
        ids = np.asarray(object_ids, dtype=np.int64)
        if ids.shape != (t_len,):
            raise ValueError(f"relabel_episode: object_ids has shape {ids.shape}, expected ({t_len},)")

    out = {
        "obs": goal_conditioned(obs, goal),
        "action": actions,
        "reward": rewards,
        "next_obs": goal_conditioned(next_obs, goal),
        "done": dones,
    }
    if ids is not None:
        out["object_id"] = ids
    if only_failed and float(rewards.sum()) != 0.0:
        return out  # report §4.3: episodes that earned reward keep their real goal only

    if strategy == "final":
        src = np.arange(t_len)
        fake = np.broadcast_to(ag[t_len], (t_len, g_dim))
    else:
        rng = rng if rng is not None else np.random.default_rng()
        src = np.repeat(np.arange(t_len), int(k))
        # future state index j uniform in [t + 1, T]
        j = rng.integers(src + 1, t_len + 1)
        fake = ag[j]
    achieved_next = ag[src + 1]
    hit = np.linalg.norm(achieved_next - fake, axis=-1) <= tolerance

    relabelled = {
        "obs": goal_conditioned(obs[src], fake),
        "action": actions[src],
        "reward": hit.astype(np.float32),
        "next_obs": goal_conditioned(next_obs[src], fake),
        "done": dones[src],
    }
    if ids is not None:
        relabelled["object_id"] = ids[src]
    return {key: np.concatenate([out[key], relabelled[key]], axis=0) for key in out}
