"""Evaluation (no exploration) and success burn-in collection (report §4.4) with a saved agent."""

from __future__ import annotations

import copy
import itertools
import sys
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from kuka_rl.checkpoint import is_policy_file, load_checkpoint, load_policy, restore_agent
from kuka_rl.config import Config, config_from_dict
from kuka_rl.envs.scripted import scripted_action
from kuka_rl.replay import goal_feature_names
from kuka_rl.training.common import (
    TRANSITION_KEYS,
    agent_obs,
    episode_seed,
    load_burn_in,
    make_env,
    save_burn_in,
    sim_feature_names,
    wilson_interval,
)
from kuka_rl.training.episode import Episode, rollout
from kuka_rl.training.workers import ordered_map

if TYPE_CHECKING:
    from kuka_rl.video import VideoRecorder

EVAL_SEED_OFFSET = 1_000_003  # evaluation episodes never reuse training episodes' seeds


@dataclass
class EvalResult:
    episodes: int
    successes: int
    per_object: dict[int, tuple[int, int]] = field(default_factory=dict)  # id -> (successes, episodes)
    trained_episodes: int | None = None  # the checkpoint's training episodes: which policy was evaluated
    outcomes: list[bool] = field(default_factory=list)  # success of each episode, in scene order (not in to_dict)

    @property
    def success_rate(self) -> float:
        return self.successes / self.episodes if self.episodes else 0.0

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.successes, self.episodes)

    @classmethod
    def combine(cls, parts: list[EvalResult]) -> EvalResult:
        """One result from evaluations of disjoint episode blocks of the same policy."""
        counts: dict[int, list[int]] = defaultdict(lambda: [0, 0])
        for part in parts:
            for obj, (s, n) in part.per_object.items():
                counts[obj][0] += s
                counts[obj][1] += n
        return cls(sum(p.episodes for p in parts), sum(p.successes for p in parts),
                   {k: (v[0], v[1]) for k, v in sorted(counts.items())}, parts[0].trained_episodes if parts else None,
                   [ok for part in parts for ok in part.outcomes])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (what ``kuka_rl evaluate --json`` writes and the experiment runner reads)."""
        lo, hi = self.interval
        return {"trained_episodes": self.trained_episodes, "episodes": self.episodes, "successes": self.successes,
                "success_rate": self.success_rate,
                "interval_95": [lo, hi],
                "per_object": {str(k): list(v) for k, v in sorted(self.per_object.items())}}

    def report(self) -> str:
        lo, hi = self.interval
        lines = [f"success rate {self.success_rate:.3f} ({self.successes}/{self.episodes}), "
                 f"Wilson 95% interval [{lo:.3f}, {hi:.3f}]", "per object (id: successes/episodes):"]
        for obj, (s, n) in sorted(self.per_object.items()):
            lines.append(f"  {obj:4d}: {s}/{n} = {s / n:.2f}")
        return "\n".join(lines)


def acting_config(saved: dict[str, Any], source: str) -> Config:
    """The saved run's config without its burn-in file: acting never reads it, and a shipped policy or a
    copied run must evaluate where that file does not exist."""
    saved = copy.deepcopy(saved)
    params = (saved.get("learner_node") or {}).get("ros__parameters")
    if isinstance(params, dict):
        params["burn_in_file"] = ""
    return config_from_dict(saved, source=source)


def write_eval_record(path: str | Path, checkpoint: str | Path, split: str, seed: int, result: EvalResult) -> None:
    """An evaluation as `kuka_rl evaluate --json` writes it (what the runner, plot and the benches read)."""
    import json

    from kuka_rl.checkpoint import atomic_write_bytes

    record = {"checkpoint": str(checkpoint), "split": split, "seed": seed, **result.to_dict()}
    atomic_write_bytes(path, (json.dumps(record, indent=1) + "\n").encode())


def load_acting_policy(checkpoint_path: str | Path) -> tuple[Any, Any, int | None]:
    """(config, agent, training episodes) from a checkpoint, a run directory or an exported policy."""
    if is_policy_file(checkpoint_path):
        meta, agent = load_policy(checkpoint_path)
        config = acting_config(meta["config"], str(checkpoint_path))
        return config, agent, (meta.get("counters") or {}).get("episode")
    ckpt = load_checkpoint(checkpoint_path, load_buffer=False)
    config = acting_config(ckpt.config, str(ckpt.path))
    return config, restore_agent(ckpt), ckpt.counters.get("episode")


def evaluate(checkpoint_path: str | Path, split: str = "test", episodes: int = 100, seed: int = 0,
             recorder: VideoRecorder | None = None, workers: int = 1) -> EvalResult:
    """Greedy policy (``explore=False``) on the ``split`` objects ("train", "test", "default").

    ``recorder`` (``kuka_rl.video.VideoRecorder``) runs the episodes it records; results are the same.
    ``workers`` > 1 splits the episodes over that many processes in blocks; each episode depends only on its
    seed, so the result is the same as with one.
    """
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if workers > 1 and recorder is not None:
        raise ValueError("--video records its episodes in this process: drop --workers to record")
    if workers == 1:
        return _evaluate_block(checkpoint_path, split, seed, 0, episodes, recorder)
    block = -(-episodes // (2 * workers))  # two blocks per worker: a slow block waits for less
    tasks = [(checkpoint_path, split, seed, first, min(block, episodes - first))
             for first in range(0, episodes, block)]
    return EvalResult.combine(list(ordered_map(_evaluate_block, tasks, workers, "evaluation")))


def _evaluate_block(checkpoint_path: str | Path, split: str, seed: int, first: int, count: int,
                    recorder: VideoRecorder | None = None) -> EvalResult:
    """Evaluation episodes ``first`` .. ``first + count - 1``: a top-level function, so that a worker process
    can run it."""
    config, agent, trained_episodes = load_acting_policy(checkpoint_path)
    return evaluate_policy(config, greedy_policy(config, agent), split, count, seed, reset=agent.reset,
                           recorder=recorder, trained_episodes=trained_episodes, first_episode=first)


def greedy_policy(config: Config, agent: Any) -> Callable[[np.ndarray], Any]:
    """The agent without exploration, on env features (HER's goal columns appended when it has them)."""
    goal_dim = len(goal_feature_names(config.sim.height_hack))

    def greedy(obs: np.ndarray) -> Any:
        return agent.act(agent_obs(config, obs, goal_dim), explore=False)

    return greedy


def evaluate_policy(config: Config, act: Callable[[np.ndarray], Any], split: str = "test", episodes: int = 100,
                    seed: int = 0, *, reset: Callable[[], None] = lambda: None,
                    recorder: VideoRecorder | None = None, trained_episodes: int | None = None,
                    physics: str = "exact", seed_offset: int = EVAL_SEED_OFFSET,
                    first_episode: int = 0) -> EvalResult:
    """Any policy on the env features (a kuka_rl agent, a Stable-Baselines3 model in bench/) on the same
    evaluation scenes as ``evaluate``: the exact physics, seeds never used in training. ``physics``,
    ``seed_offset`` are for policy selection only (kuka_rl.training.selection: its own scenes);
    ``first_episode`` skips the scenes an earlier selection round or another worker's block plays."""
    env = make_env(config, objects=split, physics=physics)  # exact unless a selection asks for its own
    counts: dict[int, list[int]] = defaultdict(lambda: [0, 0])
    outcomes = []
    run = recorder.rollout if recorder is not None else rollout
    try:
        for episode in range(first_episode, first_episode + episodes):
            ep, _ = run(env, act, seed=episode_seed(seed + seed_offset, episode), reset_policy=reset)
            outcomes.append(bool(ep.success))
            counts[ep.object_id][0] += int(ep.success)
            counts[ep.object_id][1] += 1
    finally:
        env.close()
    return EvalResult(episodes, sum(outcomes), {k: (v[0], v[1]) for k, v in counts.items()}, trained_episodes,
                      outcomes)


def collect_burn_in(
    checkpoint_path: str | Path, transitions: int, out: str | Path, *, explore: bool = False, seed: int = 0,
    physics: str | None = None,
) -> dict[str, Any]:
    """Runs the saved agent until ``transitions`` transitions are collected and saves them (report §4.4).

    Transitions are stored without a HER goal; the trainer gives them priority = reward under PER.
    ``physics`` collects in another profile than the agent's own (a burn-in for runs trained in ``fast``).
    Returns a summary (transitions, episodes, successes).
    """
    config, agent, _ = load_acting_policy(checkpoint_path)
    if physics is not None and physics != config.sim.physics:
        data = config.to_dict()
        data["sim_node"]["ros__parameters"]["physics"] = physics
        config = config_from_dict(data, source=f"{checkpoint_path} with physics {physics!r}")
    goal_dim = len(goal_feature_names(config.sim.height_hack))

    def act(obs: np.ndarray) -> np.ndarray:
        return agent.act(agent_obs(config, obs, goal_dim), explore=explore)

    source = {"checkpoint": str(checkpoint_path), "explore": explore, "physics": config.sim.physics}
    return _collect(config, _episodes(config, act, agent.reset, seed), transitions, out, source)


#: Episodes per task when a scripted burn-in is split over processes: a few seconds of work per env built.
BURN_IN_BLOCK = 40


def collect_scripted_burn_in(config: Config, transitions: int, out: str | Path, *, seed: int = 0,
                             workers: int = 1, block: int = BURN_IN_BLOCK) -> dict[str, Any]:
    """Burn-in transitions from the scripted controller (``kuka_rl.envs.scripted``) instead of a trained agent.

    The report's §4.4/§4.5 assume "a set of transition tuples of rewarded trajectories or a trained agent";
    a hand-written controller that centres the gripper over the object is the cheapest such source (with
    the footprint features it also turns the gripper to the footprint's long side).
    Continuous actions only (the controller has no discrete form). ``workers`` > 1 splits the episodes over
    that many processes in blocks of ``block`` episodes; each episode depends only on its seed, so the file
    is the same as with one.
    """
    if config.discrete:
        raise ValueError("scripted burn-in needs a continuous action_type (the scripted controller is continuous)")
    if workers < 1 or block < 1:
        raise ValueError(f"workers and block must be >= 1, got {workers} and {block}")
    names = sim_feature_names(config)
    source = {"scripted": True, "seed": seed, "physics": config.sim.physics, "features": list(names)}
    if workers == 1:
        episodes = _episodes(config, _scripted_policy(config), lambda: None, seed)
    else:
        episodes = _scripted_blocks(config, seed, workers, block)
    return _collect(config, episodes, transitions, out, source)


def _scripted_policy(config: Config) -> Callable[[np.ndarray], np.ndarray]:
    height_hack, names = config.sim.height_hack, sim_feature_names(config)
    return lambda obs: scripted_action(obs, height_hack, names)


def _burn_in_seed(seed: int, episode: int) -> int:
    return episode_seed(seed + 2 * EVAL_SEED_OFFSET, episode)


def _episodes(config: Config, act: Callable[[np.ndarray], Any], reset: Callable[[], None], seed: int,
              first: int = 0, count: int | None = None) -> Iterator[Episode]:
    """Burn-in episodes ``first``, ``first + 1``, ... (``count`` of them, else without end) from one env."""
    env = make_env(config)
    try:
        for episode in itertools.count(first) if count is None else range(first, first + count):
            yield rollout(env, act, seed=_burn_in_seed(seed, episode), reset_policy=reset)[0]
    finally:
        env.close()


def _scripted_block(config_data: dict[str, Any], seed: int, first: int, count: int) -> list[Episode]:
    """One block of scripted burn-in episodes: a top-level function, so that a worker process can run it."""
    config = config_from_dict(config_data, source="scripted burn-in worker")
    return list(_episodes(config, _scripted_policy(config), lambda: None, seed, first, count))


def _scripted_blocks(config: Config, seed: int, workers: int, block: int) -> Iterator[Episode]:
    data = config.to_dict()  # once: each task carries the same config
    tasks = ((data, seed, first, block) for first in itertools.count(0, block))
    blocks = ordered_map(_scripted_block, tasks, workers, "burn-in")
    try:
        for episodes in blocks:
            yield from episodes
    finally:
        blocks.close()  # enough collected: the blocks not yet started are cancelled


SCRIPTED_BURN_IN_FILE = "burn_in.safetensors"


def prepare_scripted_burn_in(config: Config, out: str | Path, workers: int = 1) -> Config:
    """``learner_node.burn_in_scripted``: collects the run's scripted transitions into
    ``<out>/burn_in.safetensors`` (seeded by the run; one already there from the same seed, count and
    physics is kept: a rerun after a crash) and returns the config that burns in from that file.
    Without the key, ``config`` unchanged. One place for `kuka_rl train` and `kuka_rl launch` (``workers``:
    processes that collect it, the same file with any number)."""
    lc = config.learner
    if not lc.burn_in_scripted:
        return config
    path = Path(out) / SCRIPTED_BURN_IN_FILE
    if not _scripted_file_matches(path, lc.burn_in_transitions, lc.seed, config):
        Path(out).mkdir(parents=True, exist_ok=True)
        summary = collect_scripted_burn_in(config, lc.burn_in_transitions, path, seed=lc.seed, workers=workers)
        print(f"scripted burn-in: {summary['transitions']} transitions from {summary['episodes']} episodes "
              f"({summary['successes']} successes) in {path}", file=sys.stderr)
    data = config.to_dict()
    data["learner_node"]["ros__parameters"].update(burn_in_file=str(path), burn_in_scripted=False)
    return config_from_dict(data, source=str(path))


def _scripted_file_matches(path: Path, transitions: int, seed: int, config: Config) -> bool:
    if not path.is_file():
        return False
    try:
        arrays, meta = load_burn_in(path)
    except ValueError:
        return False
    return (meta.get("scripted") is True and meta.get("seed") == seed and meta.get("physics") == config.sim.physics
            and meta.get("features") == list(sim_feature_names(config))
            and len(arrays["reward"]) == transitions)


def _collect(config: Config, source_episodes: Iterator[Episode], transitions: int, out: str | Path,
             source: dict[str, Any]) -> dict[str, Any]:
    """Episodes in order until ``transitions`` are in, cut there, saved with what made them."""
    from tqdm import tqdm

    parts: list[dict[str, np.ndarray]] = []
    collected = episodes = successes = 0
    bar = tqdm(total=transitions, desc="burn-in", unit="transition", file=sys.stderr, mininterval=2.0)
    try:
        while collected < transitions:
            ep = next(source_episodes)
            parts.append(ep.transitions(config.discrete))
            collected += len(ep)
            episodes += 1
            successes += int(ep.success)
            bar.update(min(collected, transitions) - bar.n)
            bar.set_postfix(episodes=episodes, successes=successes)
    finally:
        bar.close()
        source_episodes.close()
    arrays = {key: np.concatenate([part[key] for part in parts])[:transitions] for key in TRANSITION_KEYS}
    meta = {"feature_names": list(sim_feature_names(config)), "action_type": config.sim.action_type,
            "height_hack": config.sim.height_hack, "episodes": episodes, "successes": successes, **source}
    save_burn_in(out, arrays, meta)
    return {"transitions": int(len(arrays["reward"])), "episodes": episodes, "successes": successes}
