"""``Learner``: the whole state of a training run in one place, shared by the trainer and learner_node.

It owns the agent, the replay buffer, the GER fit, the counters, the RNG states, the progress log
(``progress.csv`` + TensorBoard) and the checkpoint. The two shells only differ in where episodes
come from and when gradient steps run:

- ``Trainer`` (kuka_rl/training/trainer.py): ``rollout`` in a local env with ``Learner.act``; after each
  env step ``record_steps(1)`` + ``train()``; at the episode's end ``add_episode``.
- ``learner_node``: ``/episodes`` messages -> ``record_steps(len(ep))`` + ``add_episode`` under a lock;
  a thread calls ``train(1)`` while ``updates_owed()``.

Episode bookkeeping (``add_episode``, in this order): the success log (GER data), the episode counter,
the GER (re)fit when due (see kuka_rl/training/learning.py ``maybe_fit_ger``; GER from scratch burns
in until every object has a success, report §7), the buffer (HER relabelling, GER term), the running
success, one progress row, and a checkpoint every ``checkpoint_every`` episodes.

Run directory (``out``)::

    config.yaml     the validated config of the run
    progress.csv    one row per episode (``CSV_COLUMNS``); on resume, rows after the checkpoint are dropped
    tb/             TensorBoard scalars (``learner_node.tensorboard``)
    ger.json        the GER fit, readable without loading the checkpoint
    checkpoint/     the latest checkpoint (kuka_rl.checkpoint)
    episodes.log    with ``episode_log`` (learner_node): the episodes accepted since that checkpoint
                    (kuka_rl.training.episode_log), replayed on resume
"""

from __future__ import annotations

import csv
import json
import math
import sys
import time
from collections import deque
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from kuka_rl.agents import make_agent
from kuka_rl.checkpoint import (
    Checkpoint,
    atomic_write_bytes,
    load_checkpoint,
    numpy_rng_state,
    remove_stale_temp_files,
    restore_agent,
    save_checkpoint,
    set_numpy_rng_state,
    set_torch_rng_state,
    torch_rng_state,
    write_policy,
)
from kuka_rl.config import RESUMABLE_KEYS, Config, resumed_config
from kuka_rl.envs.objects import resolve_object_ids
from kuka_rl.run_folder import run_markers
from kuka_rl.training.common import agent_obs
from kuka_rl.training.episode import Episode
from kuka_rl.training.episode_log import EpisodeLog
from kuka_rl.training.learning import (
    agent_hyperparams,
    base_gamma,
    exploration_value,
    gradient_step,
    layout_from_config,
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
    "steps", "env_steps", "updates", "wall_s",
)
"""``reward`` and ``intrinsic_reward``: the env's grasp reward summed over the episode (0 or 1);
``extrinsic_reward``: the GER term summed over the episode's transitions; losses: means over the
updates since the previous episode (empty before learning starts); ``exploration``: epsilon (DDQN),
noise sigma (DDPG/TD3) or entropy temperature alpha (SAC); ``wall_s``: seconds of training so far, over
every session of a resumed run (curves against wall-clock)."""

RUNNING_WINDOW = 100
SNAPSHOTS = "snapshots"  # <out>/snapshots/policy-<episode>.json: learner_node.snapshot_every
EPISODE_LOG = "episodes.log"


#: agent hyperparameters a resume may change (kuka_rl.config.RESUMABLE_KEYS)
RESUMABLE_AGENT_PARAMS = frozenset(key.rsplit(".", 1)[1] for key in RESUMABLE_KEYS if ".agent_params." in key)


class ResumeError(ValueError):
    """A checkpoint that cannot continue this run (missing, corrupt, or of another config)."""


def checkpoint_config(out: str | Path, overrides: Mapping[str, Any] | None = None) -> Config:
    """The config a run directory's checkpoint was trained with (``kuka_rl train --resume``), with the
    ``overrides`` a resume may make (``kuka_rl.config.RESUMABLE_KEYS``: learning rates, noise, schedule)."""
    try:
        checkpoint = load_checkpoint(Path(out) / "checkpoint", load_buffer=False)
    except (ValueError, KeyError, OSError) as error:
        raise ResumeError(f"cannot resume from {Path(out) / 'checkpoint'}: {error}") from None
    return resumed_config(checkpoint.config, overrides or {}, source=str(checkpoint.path))


class Learner:
    """Builds everything ``config`` describes in ``out``; ``resume`` continues from ``out/checkpoint``.

    ``episode_log`` (learner_node, whose episodes cannot be played again): every added episode is first
    appended to ``out/episodes.log``; a resume replays the ones after the checkpoint (``replayed``)."""

    def __init__(self, config: Config, out: str | Path, *, resume: bool = False,
                 log: Callable[[str], None] | None = None, episode_log: bool = False,
                 only_new_runs: bool = False) -> None:
        self.config = config
        self.out = Path(out)
        if only_new_runs and not resume and run_markers(self.out):  # it would restart the run's counters and log
            raise ResumeError(f"{str(self.out)!r} already holds a run ({', '.join(run_markers(self.out))}); resume "
                              "it or choose another folder")
        self.log = log or (lambda text: print(text, file=sys.stderr))
        lc = config.learner
        torch.set_num_threads(lc.torch_threads)
        self.out.mkdir(parents=True, exist_ok=True)
        for directory in (self.out, self.out / "checkpoint"):
            remove_stale_temp_files(directory)  # left by a writer killed mid-save

        self.layout = layout = layout_from_config(config)
        self.object_ids = resolve_object_ids(config.sim.objects)
        self.agent = make_agent(lc.agent, layout.obs_dim, layout.action_dim, seed=lc.seed, **agent_hyperparams(config))
        self.gamma = base_gamma(config)
        self.buffer = make_buffer(config, layout.obs_dim, layout.action_shape, layout.action_dtype)
        self.ger = make_ger(config)
        self.success_log: list[tuple[int, list[float]]] = []  # (object id, final relative position)
        self.scratch_burn_in = bool(self.ger is not None and lc.ger_mode == "from_scratch" and not lc.burn_in_file)
        self.rng = np.random.default_rng(lc.seed)  # warm-up actions, HER "future"
        self.episode = 0
        self.env_steps = 0
        self.updates = 0
        self.wall_before_ms = 0  # training time of earlier sessions (resume)
        self.started = time.monotonic()
        self.update_budget = 0.0
        self.recent: deque[float] = deque(maxlen=RUNNING_WINDOW)
        self.losses: dict[str, list[float]] = {"critic_loss": [], "actor_loss": []}  # since the last episode
        self.last_losses: dict[str, float] = {}
        self.extra: dict[str, Any] = {}  # the shell's own checkpointed state, as restored (learner_node: streams)
        #: called at each save for the shell's current state (only then: not on every episode)
        self.extra_state: Callable[[], dict[str, Any]] | None = None
        self.episode_log = EpisodeLog(self.out / EPISODE_LOG) if episode_log else None
        self.replayed: list[Episode] = []  # episodes the resume took from the episode log (the shell's streams)
        self._replaying = False

        if resume:
            self.restore()
        elif lc.burn_in_scripted:
            raise ValueError("key 'learner_node.burn_in_scripted': the scripted transitions are collected before "
                             "the learner starts (`kuka_rl train` and `kuka_rl launch` do it); for a learner "
                             "started alone run `kuka_rl burn-in --scripted --config FILE --out F` and set "
                             "burn_in_file instead")
        elif lc.burn_in_file:
            load_burn_in_buffer(config, lc.burn_in_file, self.buffer, self.ger, layout.feature_names,
                                layout.goal_cols, self.gamma)
        config.save(self.out / "config.yaml")  # only once accepted: a refused resume leaves the run's own
        self.csv_path = self.out / "progress.csv"
        self._prepare_progress_log()
        self.writer = None
        if lc.tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(self.out / "tb"), purge_step=self.episode + 1 if resume else None)
        if self.episode_log is not None and resume:
            self._replay_log()
        elif self.episode_log is not None:
            self.episode_log.clear()

    # ------------------------------------------------------------------------------------ acting

    def act(self, obs: np.ndarray) -> Any:
        """The in-process acting policy: uniform random during warm-up and a GER burn-in, else the agent."""
        if self.env_steps < self.config.learner.warmup_steps or self.scratch_burn_in:
            return self.random_action()
        return self.agent.act(agent_obs(self.config, obs, self.layout.goal_dim), explore=self.config.actor.explore)

    def random_action(self) -> Any:
        return self.layout.random_action(self.rng)

    # ---------------------------------------------------------------------------------- training

    def record_steps(self, steps: int) -> None:
        """``steps`` env steps were taken: each owes ``updates_per_step`` gradient steps."""
        self.env_steps += steps
        self.update_budget += self.config.learner.updates_per_step * steps

    def updates_owed(self) -> int:
        return int(self.update_budget)

    def learning_started(self) -> bool:
        return learning_started(self.config, self.env_steps, len(self.buffer), self.scratch_burn_in)

    def train(self, max_updates: int | None = None) -> int:
        """Pays owed gradient steps (at most ``max_updates``); returns how many were made (0 before learning)."""
        made = 0
        paid = 0
        while self.update_budget >= 1.0 and (max_updates is None or paid < max_updates):
            self.update_budget -= 1.0
            paid += 1
            if not self.learning_started():
                continue
            info = gradient_step(self.agent, self.buffer, self.config.learner.batch_size)
            self.updates += 1
            made += 1
            for key, value in info.items():
                self.losses[key].append(value)
            self.last_losses = info
        return made

    # ---------------------------------------------------------------------------------- episodes

    def write_ahead(self, episode: Episode) -> None:
        """An episode played elsewhere (learner_node), into the episode log before anything else sees it
        (an ``OSError`` here leaves everything unchanged); then ``accept`` it."""
        if self.episode_log is not None:
            self.episode_log.append(episode, self.episode + 1)

    def accept(self, episode: Episode) -> dict[str, Any]:
        """A remote episode: its env steps, then ``add_episode``. Returns its progress row."""
        self.record_steps(len(episode))
        return self.add_episode(episode)

    def add_episode(self, episode: Episode) -> dict[str, Any]:
        """Stores one finished episode; returns (and logs) its progress row."""
        lc = self.config.learner
        success = episode.success
        if success:
            self.success_log.append((episode.object_id, [float(v) for v in episode.final_rel[: lc.ger_dim]]))
        self.episode += 1
        self._maybe_fit_ger()
        extrinsic = store_episode(self.config, self.buffer, self.ger, episode.transitions(self.config.discrete),
                                  self.layout.goal_cols, self.gamma, self.rng)
        self.recent.append(float(success))
        losses = {k: (float(np.mean(v)) if v else "") for k, v in self.losses.items()}
        self.losses = {"critic_loss": [], "actor_loss": []}
        reward = float(episode.reward.sum())
        row = {
            "episode": self.episode, "reward": reward, "success": int(success), "object_id": episode.object_id,
            "final_rel_x": float(episode.final_rel[0]), "final_rel_y": float(episode.final_rel[1]),
            "final_rel_z": float(episode.final_rel[2]), "intrinsic_reward": reward, "extrinsic_reward": extrinsic,
            **losses, "exploration": exploration_value(self.agent), "steps": len(episode),
            "env_steps": self.env_steps, "updates": self.updates, "wall_s": round(self.wall_s(), 3),
        }
        self._log_row(row)
        if self.episode % lc.checkpoint_every == 0 and not self._replaying:  # (the shell's state is not restored yet)
            self.save()
        if lc.snapshot_every and self.episode % lc.snapshot_every == 0:
            self.snapshot()
        return row

    def snapshot(self) -> Path:
        """The policy as it is now, as a policy file in ``<out>/snapshots`` (``kuka_rl select`` picks one)."""
        counters = {"episode": self.episode, "env_steps": self.env_steps, "updates": self.updates}
        return write_policy(self.out / SNAPSHOTS / f"policy-{self.episode:07d}", self.agent,
                            config=self.config.to_dict(), counters=counters, agent_hparams=self.agent.hparams(),
                            ger=None if self.ger is None else self.ger.state_dict(),
                            source=f"{self.out} episode {self.episode}")

    @property
    def success_rate(self) -> float:
        """Running success over the last ``RUNNING_WINDOW`` episodes."""
        return float(np.mean(self.recent)) if self.recent else 0.0

    def _maybe_fit_ger(self) -> None:
        force = False
        if self.ger is not None and self.ger.mode == "from_scratch" and self.scratch_burn_in:
            missing = scratch_burn_in_missing(self.success_log, self.object_ids, self.episode,
                                              self.config.learner.ger_burn_in_max_episodes)
            if missing is None:
                return
            if missing:
                self.log(f"GER from scratch: burn-in stopped after {self.episode} episodes; {len(missing)} objects "
                         "without a success use the pooled fit")
            self.scratch_burn_in = False
            force = True
        maybe_fit_ger(self.config, self.ger, self.buffer, self.success_log, self.episode, self.layout.goal_cols,
                      self.gamma, force=force)

    # ------------------------------------------------------------------------------ progress log

    def wall_s(self) -> float:
        return self.wall_before_ms / 1000 + time.monotonic() - self.started

    def _prepare_progress_log(self) -> None:
        """Fresh run: a header. Resume: keep the rows up to the checkpoint's episode (later ones are not in
        the restored state, so they are dropped; their episodes are trained again or re-received)."""
        rows = []
        if self.episode > 0 and self.csv_path.exists():
            with self.csv_path.open(newline="") as f:
                rows = [r for r in csv.DictReader(f) if int(r["episode"]) <= self.episode]
        with self.csv_path.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
            writer.writeheader()
            writer.writerows(rows)

    def _log_row(self, row: Mapping[str, Any]) -> None:
        with self.csv_path.open("a", newline="") as f:
            csv.DictWriter(f, fieldnames=CSV_COLUMNS).writerow(row)
        if self.writer is not None:
            write_scalars(self.writer, row, self.success_rate)

    # ---------------------------------------------------------------------------- checkpointing

    def save(self) -> Path:
        """Checkpoint (atomic), and the GER parameters as ger.json; then the episode log, all in it, is emptied."""
        path = self._save_checkpoint()
        if self.episode_log is not None:
            self.episode_log.clear()
        return path

    def _save_checkpoint(self) -> Path:
        lc = self.config.learner
        if self.ger is not None:
            atomic_write_bytes(self.out / "ger.json", json.dumps(self.ger.state_dict(), indent=1).encode())
        return save_checkpoint(
            self.out / "checkpoint", self.agent.state_dict(), config=self.config.to_dict(),
            counters={"episode": self.episode, "env_steps": self.env_steps, "updates": self.updates,
                      "wall_ms": int(self.wall_s() * 1000)},
            agent_hparams=self.agent.hparams(), ger=None if self.ger is None else self.ger.state_dict(),
            rng={"trainer": numpy_rng_state(self.rng), "torch": torch_rng_state()},
            buffer_state=self.buffer.state_dict(), buffer_meta={"kind": lc.replay, "size": len(self.buffer)},
            extra={
                "update_budget": self.update_budget, "recent": list(self.recent),
                "success_log": [[o, p] for o, p in self.success_log],
                "feature_names": list(self.layout.feature_names),
                "her_goal_dim": self.layout.goal_dim if lc.her else 0, "scratch_burn_in": self.scratch_burn_in,
                **self.extra, **(self.extra_state() if self.extra_state is not None else {}),
            },
        )

    def restore(self) -> None:
        """Continues from ``out/checkpoint``; refuses one whose agent does not fit this config."""
        checkpoint, saved_agent = self._load_fitting_checkpoint()
        wanted, saved = self.agent.hparams(), saved_agent.hparams()
        changed = sorted(key for key in RESUMABLE_AGENT_PARAMS if key in wanted and wanted[key] != saved.get(key))
        if changed:  # the config's agent (new learning rates or noise) takes the checkpoint's weights, moments, RNGs
            self.agent.load_state_dict(checkpoint.agent_state)
            self.log(f"resume: the agent continues with {', '.join(f'{k}={wanted[k]}' for k in changed)} "
                     f"(the checkpoint had {', '.join(f'{k}={saved.get(k)}' for k in changed)})")
        else:
            self.agent = saved_agent
        self.buffer.load_state_dict(checkpoint.buffer_state)
        if self.ger is not None and checkpoint.meta.get("ger") is not None:
            self.ger.load_state_dict(checkpoint.meta["ger"])
        set_numpy_rng_state(self.rng, checkpoint.meta["rng"]["trainer"])
        set_torch_rng_state(checkpoint.meta["rng"]["torch"])
        counters, extra = checkpoint.counters, dict(checkpoint.meta.get("extra", {}))
        self.episode, self.env_steps, self.updates = counters["episode"], counters["env_steps"], counters["updates"]
        self.wall_before_ms, self.started = counters.get("wall_ms", 0), time.monotonic()
        self.update_budget = float(extra.pop("update_budget", 0.0))
        self.recent.extend(extra.pop("recent", []))
        self.success_log = [(int(o), list(p)) for o, p in extra.pop("success_log", [])]
        self.scratch_burn_in = bool(extra.pop("scratch_burn_in", self.scratch_burn_in))
        for key in ("feature_names", "her_goal_dim"):
            extra.pop(key, None)
        self.extra = extra

    def take_replayed(self) -> list[Episode]:
        """The episodes the resume replayed from the episode log (once): the shell counts them for their streams."""
        replayed, self.replayed = self.replayed, []
        return replayed

    def _replay_log(self) -> None:
        """The episodes accepted after the checkpoint, from the episode log, added again in their order."""
        records = [(index, ep) for index, ep in self.episode_log.records() if index > self.episode]
        if self.episode_log.torn_bytes:
            self.log(f"episode log: cut off a torn last record ({self.episode_log.torn_bytes} bytes, never "
                     "acknowledged)")
        if not records:
            return
        self._replaying = True
        for _, episode in records:
            self.record_steps(len(episode))
            self.add_episode(episode)
            self.replayed.append(episode)
        self._replaying = False
        self.log(f"episode log: replayed {len(records)} episodes accepted after the checkpoint (now at episode "
                 f"{self.episode})")

    def _load_fitting_checkpoint(self) -> tuple[Checkpoint, Any]:
        path = self.out / "checkpoint"
        try:
            checkpoint = load_checkpoint(path)
            agent = restore_agent(checkpoint)
        except (ValueError, KeyError, OSError) as error:
            raise ResumeError(f"cannot resume from {path}: {error}") from None
        if agent.hparams()["obs_dim"] != self.layout.obs_dim or type(agent) is not type(self.agent):
            raise ResumeError(f"cannot resume from {path}: the checkpoint's agent does not fit this config")
        for key in ("input_shift", "input_scale"):  # the actors build theirs from the config
            if list(getattr(agent.config, key)) != list(getattr(self.agent.config, key)):
                raise ResumeError(f"cannot resume from {path}: its agent's {key} differs from this config's "
                                  "(learner_node.normalize_features changed?)")
        if checkpoint.buffer_state is None:
            raise ResumeError(f"cannot resume from {path}: the checkpoint has no replay buffer")
        return checkpoint, agent

    def describe(self) -> str:
        """One line of what this learner trains, for the logs."""
        lc = self.config.learner
        return (f"{lc.method} ({lc.agent}, replay {lc.replay}, GER {lc.ger_mode}, HER {lc.her}); budget {lc.episodes} "
                f"episodes, {lc.updates_per_step} updates/step")

    def metrics(self) -> dict[str, Any]:
        """Counters for status messages and summaries."""
        return {
            "episodes_received": self.episode, "success_rate": self.success_rate, "buffer_size": len(self.buffer),
            "env_steps": self.env_steps, "updates": self.updates, "wall_s": round(self.wall_s(), 3),
            "critic_loss": self.last_losses.get("critic_loss", math.nan),
            "actor_loss": self.last_losses.get("actor_loss", math.nan),
        }

    def close(self) -> None:
        if self.episode_log is not None:
            self.episode_log.close()
        if self.writer is not None:
            self.writer.close()
            self.writer = None
