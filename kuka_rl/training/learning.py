"""The learning computations the in-process trainer and the ROS learner_node share, written once.

``Trainer`` (kuka_rl/training/trainer.py) and ``learner_node`` both call these: how the replay buffer
is built from a config, how one episode is stored (HER relabelling, GER extrinsic term), when and how
the GER is (re)fitted, and one gradient step with its PER priority update. Neither process duplicates
any of it; they differ only in where episodes come from (a local env, or ``/episodes`` messages).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from kuka_rl.agents import Agent, make_config
from kuka_rl.agents import Batch as AgentBatch
from kuka_rl.config import Config, agent_kwargs
from kuka_rl.replay import (
    PrioritizedReplayBuffer,
    ReplayBuffer,
    episode_achieved_goals,
    goal_feature_names,
    relabel_episode,
)
from kuka_rl.replay.nstep import n_step_transitions
from kuka_rl.rewards import GaussianExtrinsicReward
from kuka_rl.task import continuous_action_dim, discrete_actions, mirror_continuous_actions, mirror_features
from kuka_rl.training.common import sim_feature_names


@dataclass(frozen=True)
class Layout:
    """Observation and action layout a config implies, without building an env."""

    feature_names: tuple[str, ...]
    goal_cols: list[int]
    goal_dim: int
    obs_dim: int  # what the agent sees (features + HER goal when HER is on)
    action_dim: int  # action vector size, or number of actions (discrete)
    action_shape: tuple[int, ...]
    action_dtype: type

    def random_action(self, rng: np.random.Generator) -> Any:
        """Uniform random: a discrete index, or a continuous action in [-1, 1] (warm-up, before any weights)."""
        if not self.action_shape:
            return np.int64(rng.integers(self.action_dim))
        return rng.uniform(-1.0, 1.0, self.action_shape).astype(np.float32)


def goal_columns_for(feature_names: tuple[str, ...], height_hack: bool) -> list[int]:
    """Feature columns of the achieved goal / relative position: (dx, dy), or (dx, dy, dz) without the hack."""
    return [feature_names.index(n) for n in goal_feature_names(height_hack)]


def layout_from_config(config: Config) -> Layout:
    """The layout ``KukaGraspEnv`` built from ``config.sim`` would have (same names and sizes)."""
    s = config.sim
    names = sim_feature_names(config)
    cols = goal_columns_for(names, s.height_hack)
    obs_dim = len(names) + (len(cols) if config.learner.her else 0)
    if config.discrete:
        return Layout(names, cols, len(cols), obs_dim, len(discrete_actions(s.height_hack)), (), np.int64)
    dim = continuous_action_dim(s.height_hack)
    return Layout(names, cols, len(cols), obs_dim, dim, (dim,), np.float32)


def make_buffer(config: Config, obs_dim: int, action_shape: tuple[int, ...], action_dtype: type) -> ReplayBuffer:
    """Uniform or prioritized replay as ``learner_node`` configures it."""
    lc = config.learner
    if lc.replay == "per":
        return PrioritizedReplayBuffer(
            lc.buffer_capacity, obs_dim, action_shape, action_dtype, seed=lc.seed,
            store_extrinsic=config.ger_enabled, scheme=lc.per_scheme, alpha=config.per_alpha,
            error_bound=config.per_error_bound, beta_steps=max(1, lc.episodes * 8),
        )
    return ReplayBuffer(
        lc.buffer_capacity, obs_dim, action_shape, action_dtype, seed=lc.seed, store_extrinsic=config.ger_enabled,
    )


def make_ger(config: Config) -> GaussianExtrinsicReward | None:
    lc = config.learner
    if not config.ger_enabled:
        return None
    return GaussianExtrinsicReward(
        dim=lc.ger_dim, mode=lc.ger_mode, min_successes=lc.ger_min_successes, refit_every=lc.ger_refit_every,
        min_sigma=lc.ger_min_sigma,
    )


def gradient_step(agent: Agent, buffer: ReplayBuffer, batch_size: int) -> dict[str, float]:
    """One gradient step on reward + extrinsic; with PER, priorities from the TD errors (report §4.2)."""
    b = buffer.sample(batch_size)
    reward = b.reward if b.extrinsic is None else b.reward + b.extrinsic
    per = isinstance(buffer, PrioritizedReplayBuffer)
    weights = b.weights if per and buffer.scheme == "schaul" else None
    info = agent.update(AgentBatch(b.obs, b.action, reward, b.next_obs, b.done, weights))
    if per:
        buffer.update_priorities(b.indices, info["td_errors"])
    out = {"critic_loss": float(info.get("critic_loss", info.get("loss", math.nan)))}
    if "actor_loss" in info:
        out["actor_loss"] = float(info["actor_loss"])
    return out


def extrinsic_terms(
    ger: GaussianExtrinsicReward | None, t: dict[str, np.ndarray], goal_cols: list[int], gamma: float
) -> np.ndarray:
    """The GER term of transitions: shaped reward minus the grasp reward (0 before any fit)."""
    if ger is None or (ger.pooled is None and not ger.params):
        return np.zeros(len(t["reward"]), dtype=np.float64)
    shaped = ger.shaped_reward(
        t["reward"], t["object_id"], np.asarray(t["obs"])[:, goal_cols], np.asarray(t["next_obs"])[:, goal_cols],
        gamma, np.asarray(t["done"]) > 0,
    )
    return shaped - t["reward"]


def store_episode(
    config: Config,
    buffer: ReplayBuffer,
    ger: GaussianExtrinsicReward | None,
    arrays: dict[str, np.ndarray],
    goal_cols: list[int],
    gamma: float,
    rng: np.random.Generator,
) -> float:
    """Adds one episode (HER-relabelled if enabled, with its GER term); returns its extrinsic sum.

    ``arrays``: obs, action, reward, next_obs, done, object_id of the episode's T transitions (features
    without any HER goal).
    """
    lc = config.learner
    if lc.her:
        ag = episode_achieved_goals(arrays["obs"], arrays["next_obs"], goal_cols)
        arrays = relabel_episode(
            arrays["obs"], arrays["action"], arrays["reward"], arrays["next_obs"], arrays["done"], ag,
            strategy=lc.her_strategy, k=lc.her_k, only_failed=lc.her_only_failed,
            tolerance=lc.her_tolerance, rng=rng, object_ids=arrays["object_id"],
        )
    extrinsic_sum = 0.0
    if ger is not None:
        arrays["extrinsic"] = extrinsic_terms(ger, arrays, goal_cols, gamma).astype(np.float32)
        extrinsic_sum = float(arrays["extrinsic"].sum())
    if lc.n_step > 1:
        arrays = n_step_transitions(arrays, lc.n_step, gamma)
    buffer.add_batch(with_mirror_images(config, arrays))  # PER "report": new transitions enter with priority 1.0
    return extrinsic_sum


def mirror_transitions(arrays: dict[str, np.ndarray], feature_names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The transitions of the mirrored scene (kuka_rl.task.mirror_features): observations and actions
    mirrored, rewards, discounts and object ids kept."""
    mirrored = dict(arrays)
    for key in ("obs", "next_obs"):
        mirrored[key] = mirror_features(arrays[key], feature_names)
    mirrored["action"] = mirror_continuous_actions(arrays["action"])
    return mirrored


def with_mirror_images(config: Config, arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``arrays`` followed by their mirror images with ``learner_node.mirror_transitions``, else unchanged."""
    if not config.learner.mirror_transitions:
        return arrays
    mirrored = mirror_transitions(arrays, sim_feature_names(config))
    return {key: np.concatenate([value, mirrored[key]]) for key, value in arrays.items()}


def relabel_buffer(buffer: ReplayBuffer, ger: GaussianExtrinsicReward | None, goal_cols: list[int],
                   gamma: float) -> None:
    """After a (re)fit: recompute every stored transition's extrinsic term (report §7)."""
    if len(buffer) == 0:
        return
    stored = buffer.as_dict()
    buffer.set_extrinsic(np.arange(len(buffer)), extrinsic_terms(ger, stored, goal_cols, gamma))


def maybe_fit_ger(
    config: Config,
    ger: GaussianExtrinsicReward | None,
    buffer: ReplayBuffer,
    success_log: list[tuple[int, list[float]]],
    episode: int,
    goal_cols: list[int],
    gamma: float,
    *,
    force: bool = False,
) -> bool:
    """Fits or refits the GER when due (see kuka_rl/training/trainer.py's docstring); True if it did.

    ``force``: from_scratch refits now (the end of its burn-in) whether or not a refit is due.
    """
    if ger is None:
        return False
    if ger.mode == "from_scratch":
        if force or ger.refit_due(episode):
            stored = buffer.as_dict()
            if np.count_nonzero(stored["reward"] > 0) >= 2:
                ger.fit_from_transitions(
                    stored["object_id"], stored["next_obs"][:, goal_cols], stored["reward"], episode=episode,
                )
                relabel_buffer(buffer, ger, goal_cols, gamma)
                return True
        return False
    # prior / potential without prior data: fit once from the first successes
    if ger.pooled is None and len(success_log) >= config.learner.ger_min_successes:
        ids = [o for o, _ in success_log]
        pts = np.asarray([p for _, p in success_log], dtype=np.float64)
        ger.fit(ids, pts, np.ones(len(ids)), episode=episode)
        relabel_buffer(buffer, ger, goal_cols, gamma)
        return True
    return False


def scratch_burn_in_missing(
    success_log: list[tuple[int, list[float]]], object_ids: Any, episode: int, max_episodes: int
) -> set[int] | None:
    """GER from scratch (report §7) burns in with random actions until every training object has a
    success, for at most ``max_episodes`` episodes. None while it goes on; else the objects still
    without a success when it ends (empty when every object has one)."""
    missing = {int(o) for o in object_ids} - {int(o) for o, _ in success_log}
    if missing and episode < max_episodes:
        return None
    return missing


def learning_started(config: Config, env_steps: int, buffer_size: int, scratch_burn_in: bool) -> bool:
    """Gradient steps start after the warm-up steps, once a batch is stored, and not during a GER burn-in."""
    lc = config.learner
    return not scratch_burn_in and env_steps >= lc.warmup_steps and buffer_size >= lc.batch_size


def exploration_value(agent: Agent) -> float:
    """epsilon (DDQN), noise sigma (DDPG/TD3) or entropy temperature alpha (SAC)."""
    if hasattr(agent, "epsilon"):
        return float(agent.epsilon)
    if hasattr(agent, "alpha"):
        return float(agent.alpha)
    return float(getattr(agent.config, "noise_sigma", math.nan))


def base_gamma(config: Config) -> float:
    """The discount of the run's agent config (the agent itself bootstraps with gamma^n_step)."""
    return float(make_config(config.learner.agent, **agent_kwargs(config)).gamma)


def agent_hyperparams(config: Config) -> dict[str, Any]:
    """``make_agent`` keyword arguments of the learning agent: with n-step returns (``n_step`` > 1) its
    bootstrap discount is gamma^n (kuka_rl/replay/nstep.py); acting does not depend on it."""
    params = agent_kwargs(config)
    if config.learner.n_step > 1:
        params["gamma"] = base_gamma(config) ** config.learner.n_step
    return params


def load_burn_in_buffer(
    config: Config,
    path: str,
    buffer: ReplayBuffer,
    ger: GaussianExtrinsicReward | None,
    feature_names: tuple[str, ...],
    goal_cols: list[int],
    gamma: float,
) -> int:
    """Report §4.4: seeds the buffer with a trained agent's transitions (PER priority = reward) and fits
    the GER from their successes. Returns the number of transitions added."""
    from kuka_rl.training.common import agent_obs, check_burn_in_fits, load_burn_in

    lc = config.learner
    arrays, meta = load_burn_in(path)
    check_burn_in_fits(meta, config, feature_names)
    n = min(len(arrays["reward"]), lc.burn_in_transitions)
    arrays = {k: v[:n] for k, v in arrays.items()}
    if ger is not None:
        if np.count_nonzero(arrays["reward"] > 0) >= 2:
            ger.fit_from_transitions(arrays["object_id"], arrays["next_obs"][:, goal_cols], arrays["reward"], episode=0)
        arrays["extrinsic"] = extrinsic_terms(ger, arrays, goal_cols, gamma).astype(np.float32)
    if lc.her:
        for key in ("obs", "next_obs"):
            arrays[key] = agent_obs(config, arrays[key], len(goal_cols))
    if lc.n_step > 1:
        arrays = n_step_transitions(arrays, lc.n_step, gamma)
    arrays = with_mirror_images(config, arrays)
    if isinstance(buffer, PrioritizedReplayBuffer):
        # priority = the transition's training reward (report §4.2); potential shaping can be < 0
        priority = arrays["reward"] + (arrays["extrinsic"] if "extrinsic" in arrays else 0.0)
        buffer.add_batch(arrays, priority=np.maximum(priority, 0.0))
    else:
        buffer.add_batch(arrays)
    return n


def write_scalars(writer: Any, row: dict[str, Any], running_success: float) -> None:
    """TensorBoard scalars of one progress row (``CSV_COLUMNS``), as trainer and learner_node log them."""
    step = row["episode"]
    writer.add_scalar("episode/success", row["success"], step)
    writer.add_scalar("episode/success_running", running_success, step)
    writer.add_scalar("episode/extrinsic_reward", row["extrinsic_reward"], step)
    writer.add_scalar("explore/exploration", row["exploration"], step)
    for key in ("critic_loss", "actor_loss"):
        if row[key] != "":
            writer.add_scalar(f"loss/{key}", row[key], step)
