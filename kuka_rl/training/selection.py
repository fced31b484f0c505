"""Policy selection: the best of a run's snapshots on validation scenes of its own.

An off-policy learner's greedy policy swings from one checkpoint to the next (the recipe's training success
moves by 10-20 points between 100-episode blocks). ``learner_node.snapshot_every`` keeps the policy every N
episodes; ``select_policy`` scores each snapshot and the final checkpoint greedily on the training objects,
in the physics the run trained in, on scenes (``VALIDATION_SEED_OFFSET``) that are neither training, burn-in
nor evaluation scenes, and writes the winner as ``<run>/selected_policy.json``. The held-out objects and the
evaluation scenes play no part, so ``kuka_rl evaluate`` of the selected policy stays an honest estimate.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kuka_rl.checkpoint import atomic_write_bytes, export_policy, load_policy, write_policy
from kuka_rl.training.evaluate import EVAL_SEED_OFFSET, _load, evaluate_policy, greedy_policy
from kuka_rl.training.learner import SNAPSHOTS

VALIDATION_SEED_OFFSET = 3 * EVAL_SEED_OFFSET  # burn-in uses 2x, evaluation 1x, training 0
SELECTED_POLICY = "selected_policy"
SELECTION_FILE = "selection.json"


@dataclass
class Candidate:
    path: Path
    episode: int
    successes: int = 0
    episodes: int = 0

    @property
    def success_rate(self) -> float:
        return self.successes / self.episodes if self.episodes else 0.0


def candidates(run: str | Path) -> list[Candidate]:
    """The run's snapshots and its final checkpoint, by training episode (one per episode: the checkpoint
    wins a tie, it holds the updates paid after the last snapshot)."""
    run = Path(run)
    found: dict[int, Path] = {}
    for sidecar in sorted((run / SNAPSHOTS).glob("policy-*.json")):
        try:
            found[int(json.loads(sidecar.read_text())["counters"]["episode"])] = sidecar
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise ValueError(f"snapshot {str(sidecar)!r} is unreadable ({error}); move it away to select") from None
    if (run / "checkpoint").is_dir():
        _, _, episode = _load(run / "checkpoint")
        found[int(episode or 0)] = run / "checkpoint"
    if not found:
        raise ValueError(f"{str(run)!r} has no snapshots and no checkpoint to select from")
    return [Candidate(path, episode) for episode, path in sorted(found.items())]


def select_policy(runs: str | Path | list[str | Path], episodes: int = 100, seed: int = 0, split: str | None = None,
                  out: str | Path | None = None, last: int | None = None,
                  progress: bool = True) -> tuple[Candidate, list[Candidate]]:
    """Scores every candidate of ``runs`` (one run, or several seeds to ship the best of; ``last``: only each
    run's last ones) on the same ``episodes`` validation scenes; the best (latest on a tie) is written as the
    policy file ``out`` (default ``<first run>/selected_policy``) and every score beside it (``selection.json``).
    ``split``: the validation objects; default, each candidate's own training objects (its ``sim_node.objects``)."""
    if episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    if last is not None and last < 1:
        raise ValueError(f"--last must be >= 1, got {last}")
    runs = [Path(runs)] if isinstance(runs, str | Path) else [Path(r) for r in runs]
    out = runs[0] / SELECTED_POLICY if out is None else Path(out)
    pool = [c for run in runs for c in candidates(run)[-(last or 0):]]
    for candidate in pool:
        config, agent, _ = _load(candidate.path)
        validation_split = split or config.sim.objects
        result = evaluate_policy(config, greedy_policy(config, agent), validation_split, episodes, seed,
                                 reset=agent.reset, physics=config.sim.physics, seed_offset=VALIDATION_SEED_OFFSET)
        candidate.successes, candidate.episodes = result.successes, result.episodes
        if progress:
            print(f"select: episode {candidate.episode:6d}: {result.successes}/{result.episodes} "
                  f"({candidate.path.name})", file=sys.stderr, flush=True)
    best = max(pool, key=lambda c: (c.successes, c.episode))  # on a tie the longer-trained
    record = {"split": validation_split, "episodes": episodes, "seed": seed, "seed_offset": VALIDATION_SEED_OFFSET,
              "physics": config.sim.physics, "selected": str(best.path), "selected_episode": best.episode,
              "candidates": [{"path": str(c.path), "episode": c.episode, "successes": c.successes,
                              "episodes": c.episodes} for c in pool]}
    _write_selected(best, out, {"selection": {k: v for k, v in record.items() if k != "candidates"}})
    atomic_write_bytes(out.parent / SELECTION_FILE, json.dumps(record, indent=1).encode())
    return best, pool


def _write_selected(best: Candidate, out: Path, extra: dict[str, Any]) -> Path:
    if best.path.is_dir():
        return export_policy(best.path, out, extra=extra)
    meta, agent = load_policy(best.path)
    return write_policy(out, agent, config=meta["config"], counters=meta["counters"],
                        agent_hparams=meta["agent_hparams"], ger=meta.get("ger"), source=str(best.path),
                        extra={**meta.get("extra", {}), **extra})
