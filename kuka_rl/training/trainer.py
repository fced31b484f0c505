"""The in-process trainer: one config file in, a run directory out. An env loop around a ``Learner``.

Per episode: ``rollout`` in the local env with ``Learner.act`` (uniform random actions for the first
``warmup_steps`` env steps and during a GER-from-scratch burn-in, then the agent with its exploration);
after every env step the learner is owed ``updates_per_step`` gradient steps and pays them at once;
at the episode's end the learner stores it (kuka_rl/training/learner.py: HER, GER, PER, progress row,
checkpoint every ``checkpoint_every`` episodes). The env seed of episode k derives from the run seed
and k, so a resumed run sees the episodes it would have seen.

When the GER is fitted (kuka_rl/training/learning.py ``maybe_fit_ger``):

- ``prior``: from the burn-in file's successes, if one is given. Otherwise from the run's own first
  successes: the fit happens once, at the first episode where ``ger_min_successes`` successes have been
  seen, and is then kept fixed (until then R_g = 0). Every fit recomputes the extrinsic term of all
  stored transitions.
- ``from_scratch`` (report §7): at the start if the buffer holds rewarded transitions, then every
  ``ger_refit_every`` episodes, from the buffer's rewarded (R > 0) transitions. Without a burn-in file,
  the run first burns in with random actions and no learning until every training object has a
  success, or for at most ``ger_burn_in_max_episodes`` episodes; the first fit happens when it ends.
- ``potential``: like ``prior``; the stored term is the potential-based shaping.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kuka_rl.config import Config
from kuka_rl.training.common import episode_seed, make_env
from kuka_rl.training.episode import rollout
from kuka_rl.training.evaluate import prepare_scripted_burn_in
from kuka_rl.training.learner import CSV_COLUMNS, RUNNING_WINDOW, Learner, checkpoint_config

__all__ = ["CSV_COLUMNS", "RUNNING_WINDOW", "TrainResult", "Trainer", "train"]


@dataclass
class TrainResult:
    episodes: int  # total episodes in the run (including those before a resume)
    env_steps: int
    updates: int
    success_rate: float  # over the episodes of this call
    out: Path


class Trainer:
    """A local env and a ``Learner``; ``train(n)`` runs n more episodes. ``resume`` reads the run's own config,
    with ``resume_overrides`` on top (``kuka_rl.config.RESUMABLE_KEYS``: a fine-tune's learning rates, noise)."""

    def __init__(self, config: Config, out: str | Path, *, resume: bool = False, progress: bool = True,
                 resume_overrides: Mapping[str, Any] | None = None) -> None:
        config = checkpoint_config(out, resume_overrides) if resume else prepare_scripted_burn_in(config, out)
        self.config = config
        self.progress = progress
        self.env = make_env(config)
        self.env.action_space.seed(config.learner.seed)
        self.learner = Learner(config, out, resume=resume)
        self.out = self.learner.out

    def train(self, episodes: int | None = None, stop: threading.Event | None = None) -> TrainResult:
        """Runs ``episodes`` more episodes (default: up to ``learner_node.episodes`` in total). ``stop`` set
        (`kuka_rl train`'s Ctrl-C / SIGTERM): after the episode in progress, a checkpoint of every finished
        episode, then ``KeyboardInterrupt`` - never mid-episode, where counters, buffer and progress.csv
        would disagree."""
        learner, lc = self.learner, self.config.learner
        n = max(0, lc.episodes - learner.episode) if episodes is None else int(episodes)
        successes = 0
        from tqdm import tqdm

        def after_step() -> None:
            learner.record_steps(1)
            learner.train()

        bar = tqdm(total=n, desc=lc.method, unit="ep", file=sys.stderr, disable=not self.progress)
        try:
            for _ in range(n):
                episode, _ = rollout(self.env, learner.act, seed=episode_seed(lc.seed, learner.episode),
                                     on_step=after_step, reset_policy=learner.agent.reset)
                successes += int(learner.add_episode(episode)["success"])
                bar.update(1)
                bar.set_postfix(success=f"{learner.success_rate:.2f}", steps=learner.env_steps)
                if stop is not None and stop.is_set():
                    bar.close()
                    print(f"interrupted: checkpoint at episode {learner.episode} in {learner.save()} "
                          "(--resume continues)", file=sys.stderr)
                    raise KeyboardInterrupt
        finally:
            bar.close()
        learner.save()
        if learner.writer is not None:
            learner.writer.flush()
        if learner.ger is not None and learner.ger.pooled is not None:
            print("GER fit (also in ger.json and the checkpoint):\n" + learner.ger.summary(), file=sys.stderr)
        return TrainResult(learner.episode, learner.env_steps, learner.updates, successes / n if n else 0.0,
                           self.out)

    def save(self) -> Path:
        return self.learner.save()

    def close(self) -> None:
        self.learner.close()
        self.env.close()


def train(config: Config, out: str | Path, *, episodes: int | None = None, resume: bool = False,
          progress: bool = True, stop: threading.Event | None = None,
          resume_overrides: Mapping[str, Any] | None = None) -> TrainResult:
    """Builds a ``Trainer``, runs it and closes it."""
    trainer = Trainer(config, out, resume=resume, progress=progress, resume_overrides=resume_overrides)
    try:
        return trainer.train(episodes, stop)
    finally:
        trainer.close()
