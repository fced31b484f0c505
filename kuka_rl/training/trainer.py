"""The in-process trainer: one config file in, a run directory out. Read it top to bottom.

Run directory (``out``)::

    config.yaml            the validated config this run uses
    progress.csv           one row per episode (columns: ``CSV_COLUMNS``)
    tb/                    TensorBoard scalars (if ``learner_node.tensorboard``)
    checkpoint/            the latest checkpoint (kuka_rl.checkpoint), every ``checkpoint_every`` episodes + at the end

One episode:

1. Reset the env (seed derived from the run seed and the episode index, so a resumed run sees the same
   episodes it would have seen). Act: uniform random actions for the first ``warmup_steps`` env steps
   (none when a burn-in file is given and warmup is 0), then the agent with exploration
   (``actor_node.explore``).
2. After every env step, ``updates_per_step`` gradient steps (fractions accumulate), once the buffer holds
   ``batch_size`` transitions and warm-up is over. Each samples the buffer, trains on reward + extrinsic,
   and, with PER, refreshes the sampled priorities from the TD errors (report §4.2).
3. At the episode's end, its transitions go into the buffer. HER (report §4.3): observations carry the
   goal (the origin); failed episodes are also stored relabelled with the final state as goal.
   GER (report §4.5, §7): each transition's extrinsic term R_g(s') (additive modes) or
   gamma * Phi(s') * (1 - done) - Phi(s) (potential) is stored beside the reward.

When the GER is fitted:

- ``prior``: from the burn-in file's successes, if one is given. Otherwise from the run's own first
  successes: the fit happens once, at the first episode where ``ger_min_successes`` successes have been
  seen, and is then kept fixed (until then R_g = 0). Every fit recomputes the extrinsic term of all
  stored transitions.
- ``from_scratch`` (report §7): at the start if the buffer holds rewarded transitions, then every
  ``ger_refit_every`` episodes, from the buffer's rewarded (R > 0) transitions; buffer extrinsic terms
  are recomputed (``buffer.set_extrinsic``). Without a burn-in file, the run first burns in with random
  actions and no learning until every training object has a success (the report's assumption), or
  for at most ``ger_burn_in_max_episodes`` episodes (objects still without a success then use the
  pooled fit); the first fit happens when that burn-in ends.
- ``potential``: like ``prior``; the stored term is the potential-based shaping.
"""

from __future__ import annotations

import csv
import json
import sys
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from kuka_rl.agents import make_agent
from kuka_rl.checkpoint import (
    atomic_write_bytes,
    load_checkpoint,
    numpy_rng_state,
    restore_agent,
    save_checkpoint,
    set_numpy_rng_state,
    set_torch_rng_state,
    torch_rng_state,
)
from kuka_rl.config import Config, agent_kwargs, config_from_dict
from kuka_rl.replay import ReplayBuffer
from kuka_rl.training.common import (
    action_spec,
    agent_obs,
    episode_seed,
    goal_columns,
    make_env,
)
from kuka_rl.training.learning import (
    agent_gamma,
    exploration_value,
    extrinsic_terms,
    gradient_step,
    learning_started,
    load_burn_in_buffer,
    make_buffer,
    make_ger,
    maybe_fit_ger,
    scratch_burn_in_missing,
    store_episode,
    write_scalars,
)

CSV_COLUMNS = (
    "episode", "reward", "success", "object_id", "final_rel_x", "final_rel_y", "final_rel_z",
    "intrinsic_reward", "extrinsic_reward", "critic_loss", "actor_loss", "exploration",
    "steps", "env_steps", "updates",
)
"""``reward`` and ``intrinsic_reward``: the env's grasp reward summed over the episode (0 or 1);
``extrinsic_reward``: the GER term summed over the episode's transitions; losses: means over the
episode's updates (empty before learning starts); ``exploration``: epsilon (DDQN), noise sigma
(DDPG/TD3) or entropy temperature alpha (SAC)."""

RUNNING_WINDOW = 100


@dataclass
class TrainResult:
    episodes: int  # total episodes in the run (including those before a resume)
    env_steps: int
    updates: int
    success_rate: float  # over the episodes of this call
    out: Path


class Trainer:
    """Builds everything a config describes; ``train(n)`` runs n more episodes."""

    def __init__(self, config: Config, out: str | Path, *, resume: bool = False, progress: bool = True) -> None:
        self.out = Path(out)
        self.progress = progress
        checkpoint = None
        if resume:
            checkpoint = load_checkpoint(self.out / "checkpoint")
            config = config_from_dict(checkpoint.config, source=str(self.out / "checkpoint"))
        self.config = config
        lc = config.learner
        torch.set_num_threads(lc.torch_threads)
        self.out.mkdir(parents=True, exist_ok=True)
        config.save(self.out / "config.yaml")

        # ---- env, observation layout, agent ----
        self.env = make_env(config)
        self.goal_cols = goal_columns(self.env)
        self.goal_dim = len(self.goal_cols)
        self.obs_dim = len(self.env.feature_names) + (self.goal_dim if lc.her else 0)
        action_dim, self.action_shape, action_dtype = action_spec(self.env)
        self.env.action_space.seed(lc.seed)
        self.agent = make_agent(lc.agent, self.obs_dim, action_dim, seed=lc.seed, **agent_kwargs(config))
        self.gamma = agent_gamma(self.agent)

        # ---- replay, GER (kuka_rl.training.learning: shared with learner_node) ----
        self.buffer: ReplayBuffer = make_buffer(config, self.obs_dim, self.action_shape, action_dtype)
        self.ger = make_ger(config)
        self.success_log: list[tuple[int, list[float]]] = []  # (object id, final relative position)
        # report §7: GER from scratch burns in until every object has a success
        self.scratch_burn_in = bool(self.ger is not None and lc.ger_mode == "from_scratch" and not lc.burn_in_file)

        # ---- counters and RNG ----
        self.rng = np.random.default_rng(lc.seed)  # warm-up actions, HER "future"
        self.episode = 0
        self.env_steps = 0
        self.updates = 0
        self.update_budget = 0.0
        self.recent: deque[float] = deque(maxlen=RUNNING_WINDOW)

        if checkpoint is not None:
            self._restore(checkpoint)
        elif lc.burn_in_file:
            self._load_burn_in(lc.burn_in_file)

        self.csv_path = self.out / "progress.csv"
        self._prepare_csv()
        self.writer = None
        if lc.tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(self.out / "tb"), purge_step=self.episode + 1 if resume else None)

    # ================================================================================== main loop

    def train(self, episodes: int | None = None) -> TrainResult:
        """Runs ``episodes`` more episodes (default: up to ``learner_node.episodes`` in total)."""
        lc = self.config.learner
        n = max(0, lc.episodes - self.episode) if episodes is None else int(episodes)
        successes = 0
        from tqdm import tqdm

        bar = tqdm(total=n, desc=lc.method, unit="ep", file=sys.stderr, disable=not self.progress)
        try:
            for _ in range(n):
                row = self._run_episode()
                successes += int(row["success"])
                self._log(row)
                bar.update(1)
                bar.set_postfix(success=f"{np.mean(self.recent):.2f}", steps=self.env_steps)
                if self.episode % lc.checkpoint_every == 0:
                    self.save()
        finally:
            bar.close()
        self.save()
        if self.writer is not None:
            self.writer.flush()
        if self.ger is not None and self.ger.pooled is not None:
            print("GER fit (also in ger.json and the checkpoint):\n" + self.ger.summary(), file=sys.stderr)
        return TrainResult(self.episode, self.env_steps, self.updates, successes / n if n else 0.0, self.out)

    def _run_episode(self) -> dict[str, Any]:
        lc = self.config.learner
        obs, info = self.env.reset(seed=episode_seed(lc.seed, self.episode))
        self.agent.reset()
        object_id = int(info["object_id"])
        episode: dict[str, list] = {k: [] for k in ("obs", "action", "reward", "next_obs", "done")}
        losses: dict[str, list[float]] = {"critic_loss": [], "actor_loss": []}
        done = False
        while not done:
            # 1. act
            if self.env_steps < lc.warmup_steps or self.scratch_burn_in:
                action = self._random_action()
            else:
                action = self.agent.act(agent_obs(self.config, obs, self.goal_dim), explore=self.config.actor.explore)
            next_obs, reward, terminated, truncated, info = self.env.step(action)
            done = terminated or truncated
            for key, value in (("obs", obs), ("action", action), ("reward", reward), ("next_obs", next_obs),
                               ("done", float(terminated))):
                episode[key].append(value)
            obs = next_obs
            self.env_steps += 1
            # 2. learn
            self.update_budget += lc.updates_per_step
            while self.update_budget >= 1.0:
                self.update_budget -= 1.0
                if self._learning_started():
                    for key, value in self._update().items():
                        losses[key].append(value)

        # 3. store
        arrays = {k: np.asarray(v) for k, v in episode.items()}
        arrays["obs"] = arrays["obs"].astype(np.float32)
        arrays["next_obs"] = arrays["next_obs"].astype(np.float32)
        arrays["action"] = arrays["action"].astype(np.int64 if self.config.discrete else np.float32)
        arrays["reward"] = arrays["reward"].astype(np.float32)
        arrays["done"] = arrays["done"].astype(np.float32)
        arrays["object_id"] = np.full(len(arrays["reward"]), object_id, dtype=np.int64)
        success = bool(info["grasp_success"])
        final_rel = [float(info["rel_x"]), float(info["rel_y"]), float(info["rel_z"])]
        if success:
            self.success_log.append((object_id, final_rel[: lc.ger_dim]))
        self.episode += 1
        self._maybe_fit_ger()
        extrinsic = self._store(arrays)

        self.recent.append(float(success))
        return {
            "episode": self.episode,
            "reward": float(arrays["reward"].sum()),
            "success": int(success),
            "object_id": object_id,
            "final_rel_x": final_rel[0],
            "final_rel_y": final_rel[1],
            "final_rel_z": final_rel[2],
            "intrinsic_reward": float(arrays["reward"].sum()),
            "extrinsic_reward": extrinsic,
            "critic_loss": _mean_or_blank(losses["critic_loss"]),
            "actor_loss": _mean_or_blank(losses["actor_loss"]),
            "exploration": self._exploration(),
            "steps": len(arrays["reward"]),
            "env_steps": self.env_steps,
            "updates": self.updates,
        }

    def _random_action(self) -> np.ndarray:
        if self.config.discrete:
            return np.int64(self.rng.integers(self.env.action_space.n))
        return self.rng.uniform(-1.0, 1.0, self.action_shape).astype(np.float32)

    def _learning_started(self) -> bool:
        return learning_started(self.config, self.env_steps, len(self.buffer), self.scratch_burn_in)

    def _end_scratch_burn_in(self) -> bool:
        """Report §7: has every training object had a success (or the burn-in cap been reached)?"""
        missing = scratch_burn_in_missing(self.success_log, self.env.object_ids, self.episode,
                                          self.config.learner.ger_burn_in_max_episodes)
        if missing is None:
            return False
        if missing:
            print(f"GER from scratch: burn-in stopped after {self.episode} episodes; {len(missing)} objects "
                  "without a success use the pooled fit", file=sys.stderr)
        return True

    def _update(self) -> dict[str, float]:
        """One gradient step on reward + extrinsic; PER priorities from the TD errors."""
        out = gradient_step(self.agent, self.buffer, self.config.learner.batch_size)
        self.updates += 1
        return out

    def _store(self, arrays: dict[str, np.ndarray]) -> float:
        """Adds one episode (HER-relabelled if enabled, with its GER term); returns its extrinsic sum."""
        return store_episode(self.config, self.buffer, self.ger, arrays, self.goal_cols, self.gamma, self.rng)

    # ======================================================================================== GER

    def _extrinsic(self, t: dict[str, np.ndarray]) -> np.ndarray:
        """The GER term of transitions: shaped reward minus the grasp reward."""
        return extrinsic_terms(self.ger, t, self.goal_cols, self.gamma)

    def _maybe_fit_ger(self) -> None:
        force = False
        if self.ger is not None and self.ger.mode == "from_scratch" and self.scratch_burn_in:
            if not self._end_scratch_burn_in():
                return
            self.scratch_burn_in = False
            force = True
        maybe_fit_ger(self.config, self.ger, self.buffer, self.success_log, self.episode, self.goal_cols, self.gamma,
                      force=force)

    # ==================================================================================== burn-in

    def _load_burn_in(self, path: str) -> None:
        """Report §4.4: seed the buffer with a trained agent's transitions; PER priority = reward."""
        load_burn_in_buffer(self.config, path, self.buffer, self.ger, self.env.feature_names, self.goal_cols,
                            self.gamma)

    # ================================================================================ logging

    def _exploration(self) -> float:
        return exploration_value(self.agent)

    def _prepare_csv(self) -> None:
        """Fresh run: header. Resume: drop rows logged after the checkpoint (they will be rerun)."""
        rows = []
        if self.episode > 0 and self.csv_path.exists():
            with self.csv_path.open(newline="") as f:
                rows = [r for r in csv.DictReader(f) if int(r["episode"]) <= self.episode]
        with self.csv_path.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
            writer.writeheader()
            writer.writerows(rows)

    def _log(self, row: dict[str, Any]) -> None:
        with self.csv_path.open("a", newline="") as f:
            csv.DictWriter(f, fieldnames=CSV_COLUMNS).writerow(row)
        if self.writer is not None:
            write_scalars(self.writer, row, float(np.mean(self.recent)))

    # ============================================================================ checkpointing

    def save(self) -> Path:
        """Checkpoint (atomic), and the GER parameters as ger.json for reading without loading it."""
        lc = self.config.learner
        if self.ger is not None:
            atomic_write_bytes(self.out / "ger.json", json.dumps(self.ger.state_dict(), indent=1).encode())
        buffer_meta = {"kind": lc.replay, "size": len(self.buffer)}
        return save_checkpoint(
            self.out / "checkpoint",
            self.agent.state_dict(),
            config=self.config.to_dict(),
            counters={"episode": self.episode, "env_steps": self.env_steps, "updates": self.updates},
            agent_hparams=self.agent.hparams(),
            ger=None if self.ger is None else self.ger.state_dict(),
            rng={"trainer": numpy_rng_state(self.rng), "torch": torch_rng_state()},
            buffer_state=self.buffer.state_dict(),
            buffer_meta=buffer_meta,
            extra={
                "update_budget": self.update_budget,
                "recent": list(self.recent),
                "success_log": [[o, p] for o, p in self.success_log],
                "feature_names": list(self.env.feature_names),
                "her_goal_dim": self.goal_dim if lc.her else 0,
                "scratch_burn_in": self.scratch_burn_in,
            },
        )

    def _restore(self, checkpoint: Any) -> None:
        self.agent = restore_agent(checkpoint)
        counters = checkpoint.counters
        self.episode, self.env_steps, self.updates = counters["episode"], counters["env_steps"], counters["updates"]
        if checkpoint.buffer_state is None:
            raise ValueError(f"checkpoint {str(checkpoint.path)!r} has no replay buffer; cannot resume training")
        self.buffer.load_state_dict(checkpoint.buffer_state)
        if self.ger is not None and checkpoint.meta.get("ger") is not None:
            self.ger.load_state_dict(checkpoint.meta["ger"])
        set_numpy_rng_state(self.rng, checkpoint.meta["rng"]["trainer"])
        set_torch_rng_state(checkpoint.meta["rng"]["torch"])
        extra = checkpoint.meta.get("extra", {})
        self.update_budget = float(extra.get("update_budget", 0.0))
        self.recent.extend(extra.get("recent", []))
        self.success_log = [(int(o), list(p)) for o, p in extra.get("success_log", [])]
        self.scratch_burn_in = bool(extra.get("scratch_burn_in", self.scratch_burn_in))

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
        self.env.close()


def _mean_or_blank(values: list[float]) -> float | str:
    return float(np.mean(values)) if values else ""


def train(config: Config, out: str | Path, *, episodes: int | None = None, resume: bool = False,
          progress: bool = True) -> TrainResult:
    """Builds a ``Trainer``, runs it and closes it."""
    trainer = Trainer(config, out, resume=resume, progress=progress)
    try:
        return trainer.train(episodes)
    finally:
        trainer.close()

