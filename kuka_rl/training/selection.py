"""Policy selection: the best of a run's snapshots on validation scenes of its own.

An off-policy learner's greedy policy swings from one checkpoint to the next (the recipe's training success
moves by 10-20 points between 100-episode blocks). ``learner_node.snapshot_every`` keeps the policy every N
episodes; ``select_policy`` scores each snapshot and the final checkpoint greedily on the training objects,
in the physics the run trained in, on scenes (``VALIDATION_SEED_OFFSET``) that are neither training, burn-in
nor evaluation scenes, and writes the winner as ``<run>/selected_policy.json``. The held-out objects and the
evaluation scenes play no part, so ``kuka_rl evaluate`` of the selected policy stays an honest estimate.

``score_during`` runs the training command itself and scores each snapshot as it appears, at the lowest CPU
priority (the graph leaves part of the cores idle): the selection afterwards scores only what is left, with
the same result, since a score depends only on the snapshot's weights and the validation scenes.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kuka_rl.checkpoint import atomic_write_bytes, export_policy, load_policy, write_policy
from kuka_rl.envs.objects import VALIDATION_SPLITS
from kuka_rl.training.evaluate import EVAL_SEED_OFFSET, evaluate_policy, greedy_policy, load_acting_policy
from kuka_rl.training.learner import SNAPSHOTS
from kuka_rl.training.workers import ordered_map

VALIDATION_SEED_OFFSET = 3 * EVAL_SEED_OFFSET  # burn-in uses 2x, evaluation 1x, training 0
SELECTED_POLICY = "selected_policy"
SELECTION_FILE = "selection.json"


@dataclass
class Candidate:
    path: Path
    episode: int
    successes: int = 0
    episodes: int = 0
    final_successes: int = 0  # a finalist's second round, on validation scenes the first round did not use
    final_episodes: int = 0

    @property
    def success_rate(self) -> float:
        total = self.episodes + self.final_episodes
        return (self.successes + self.final_successes) / total if total else 0.0


Score = tuple[int, int, str, str]  # successes, episodes, validation objects, physics


def candidates(run: str | Path) -> list[Candidate]:
    """The run's snapshots and its final checkpoint, by training episode (one per episode: the checkpoint
    wins a tie, it holds the updates paid after the last snapshot)."""
    run = Path(run)
    found = {c.episode: c.path for c in snapshots(run)}
    if (run / "checkpoint").is_dir():
        _, _, episode = load_acting_policy(run / "checkpoint")
        found[int(episode or 0)] = run / "checkpoint"
    if not found:
        raise ValueError(f"{str(run)!r} has no snapshots and no checkpoint to select from")
    return [Candidate(path, episode) for episode, path in sorted(found.items())]


def snapshots(run: Path) -> list[Candidate]:
    """The run's snapshots alone (none yet: an empty list), by training episode."""
    found: dict[int, Path] = {}
    for sidecar in sorted((run / SNAPSHOTS).glob("policy-*.json")):
        try:
            found[int(json.loads(sidecar.read_text())["counters"]["episode"])] = sidecar
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise ValueError(f"snapshot {str(sidecar)!r} is unreadable ({error}); move it away to select") from None
    return [Candidate(path, episode) for episode, path in sorted(found.items())]


def _score(path: Path, split: str | None, episodes: int, seed: int, first_episode: int) -> Score:
    """One candidate's score: a top-level function, so that a worker process can run it."""
    config, agent, _ = load_acting_policy(path)
    validation_split = split or config.sim.objects
    result = evaluate_policy(config, greedy_policy(config, agent), validation_split, episodes, seed,
                             reset=agent.reset, physics=config.sim.physics, seed_offset=VALIDATION_SEED_OFFSET,
                             first_episode=first_episode)
    return result.successes, result.episodes, validation_split, config.sim.physics


def _score_all(pool: list[Candidate], split: str | None, episodes: int, seed: int, first_episode: int,
               workers: int, progress: bool, label: str, known: dict[str, Score] | None = None) -> list[Score]:
    """Scores ``pool`` (``workers`` processes; 1: this one) but the ones ``known`` holds (by
    ``snapshot_key``), and prints each score in candidate order."""
    known = known or {}
    keys = [snapshot_key(c.path) if known else None for c in pool]  # no scores to look up: no files to hash
    tasks = [(c.path, split, episodes, seed, first_episode) for c, key in zip(pool, keys, strict=True)
             if key not in known]
    fresh = ordered_map(_score, tasks, workers, "selection")
    results = []
    for candidate, key in zip(pool, keys, strict=True):
        score = known[key] if key in known else next(fresh)
        results.append(score)
        if progress:
            when = " (scored while training)" if key in known else ""
            print(f"select{label}: episode {candidate.episode:6d}: {score[0]}/{score[1]} "
                  f"({candidate.path.name}){when}", file=sys.stderr, flush=True)
    return results


def snapshot_key(path: Path) -> str | None:
    """What a snapshot's score depends on (its sidecar names its weights' sha256); None for a checkpoint
    directory, which changes while a run trains."""
    try:
        return None if path.is_dir() else f"{path}:{hashlib.sha256(path.read_bytes()).hexdigest()}"
    except OSError:
        return None


def score_during(command: Sequence[str], runs: list[Path], split: str | None, episodes: int, seed: int,
                 progress: bool = True, poll_s: float = 2.0, nice: int = 19) -> tuple[int, dict[str, Score]]:
    """Runs ``command`` (the training that writes ``runs``' snapshots) and meanwhile, in this process at
    ``nice``, scores each snapshot as it appears, as the first round of ``select_policy`` would. Returns the
    command's exit code and the scores by ``snapshot_key``. The snapshots not scored when it exits are left
    to the selection's workers. Ctrl-C reaches the command too (same process group); SIGTERM is passed on."""
    from kuka_rl.training.workers import one_torch_thread

    child = subprocess.Popen(list(command))
    previous = signal.signal(signal.SIGTERM, lambda *_: child.terminate())
    os.nice(nice)  # after the start: the training keeps its priority, the scoring takes what it leaves idle
    one_torch_thread()
    scores: dict[str, Score] = {}
    unscored: set[str | None] = set()  # a snapshot that fails here fails again, with its message, in select
    try:
        while child.poll() is None:
            done = scores.keys() | unscored
            pending = [(c, key) for c in _readable_snapshots(runs) if (key := snapshot_key(c.path)) not in done]
            if not pending:
                try:
                    child.wait(timeout=poll_s)
                except subprocess.TimeoutExpired:
                    pass
                continue
            candidate, key = pending[0]
            try:
                scores[key] = score = _score(candidate.path, split, episodes, seed, 0)
            except Exception:  # noqa: BLE001 - never stops the training; select reports it
                unscored.add(key)
                continue
            if progress:
                print(f"select (while training): episode {candidate.episode:6d}: {score[0]}/{score[1]} "
                      f"({candidate.path.name})", file=sys.stderr, flush=True)
    except KeyboardInterrupt:  # the training had the Ctrl-C too: let it stop as it does
        child.wait()
        raise
    except BaseException:
        child.terminate()
        child.wait()
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)
    return child.returncode, scores


def _readable_snapshots(runs: list[Path]) -> list[Candidate]:
    found = []
    for run in runs:
        try:
            found += snapshots(run)
        except ValueError:
            pass  # select names it afterwards
    return found


def check_selection(episodes: int, last: int | None, finalists: int, final_episodes: int, workers: int,
                    split: str | None) -> None:
    """``select_policy``'s arguments, checked before anything runs (with ``--during``: before the training)."""
    if episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    if last is not None and last < 1:
        raise ValueError(f"--last must be >= 1, got {last}")
    if finalists < 0 or final_episodes < 0 or bool(finalists) != bool(final_episodes):
        raise ValueError(f"--finalists and --final-episodes go together, both >= 1 (got {finalists} and "
                         f"{final_episodes})")
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if split not in (None, *VALIDATION_SPLITS):
        raise ValueError(f"--split must be one of {', '.join(VALIDATION_SPLITS)}, got {split!r}: the held-out objects "
                         "play no part in selection, so their evaluation stays honest")


def select_policy(runs: str | Path | list[str | Path], episodes: int = 100, seed: int = 0, split: str | None = None,
                  out: str | Path | None = None, last: int | None = None, finalists: int = 0,
                  final_episodes: int = 0, workers: int = 1, progress: bool = True,
                  known: dict[str, Score] | None = None) -> tuple[Candidate, list[Candidate]]:
    """Scores every candidate of ``runs`` (one run, or several seeds to ship the best of; ``last``: only each
    run's last ones) on the same ``episodes`` validation scenes; the best (latest on a tie) is written as the
    policy file ``out`` (default ``<first run>/selected_policy``) and every score beside it (``selection.json``).
    ``split``: the validation objects; default, each candidate's own training objects (its ``sim_node.objects``);
    ``train`` (the 900 objects the held-out ones are not) favours a policy that generalises across shapes.

    ``finalists`` > 0: the best ``finalists`` of that round (a tie at the cut: the later episodes) play
    ``final_episodes`` more validation scenes each, and the most successes over both rounds wins. Picking the
    best of many on 100 scenes overrates the winner (a candidate that drew easy scenes); the second round's
    fresh scenes shrink that winner's curse. ``known``: first-round scores already played (``score_during``)."""
    check_selection(episodes, last, finalists, final_episodes, workers, split)
    runs = [Path(runs)] if isinstance(runs, str | Path) else [Path(r) for r in runs]
    out = policy_stem(runs, out)
    pool = [c for run in runs for c in candidates(run)[-(last or 0):]]
    scores = _score_all(pool, split, episodes, seed, 0, workers, progress, "", known)
    for candidate, score in zip(pool, scores, strict=True):
        candidate.successes, candidate.episodes = score[:2]
    validation_split, physics = scores[-1][2:]
    finals = sorted(pool, key=lambda c: (c.successes, c.episode), reverse=True)[:finalists]
    final_scores = _score_all(finals, split, final_episodes, seed, episodes, workers, progress, " (final)")
    for candidate, score in zip(finals, final_scores, strict=True):
        candidate.final_successes, candidate.final_episodes = score[:2]
    best = max(finals or pool, key=lambda c: (c.successes + c.final_successes, c.episode))  # tie: longer-trained
    record = {"split": validation_split, "episodes": episodes, "seed": seed, "seed_offset": VALIDATION_SEED_OFFSET,
              "physics": physics, "last": last, "finalists": finalists, "final_episodes": final_episodes,
              "selected": str(best.path), "selected_episode": best.episode,
              "candidates": [{"path": str(c.path), "episode": c.episode, "successes": c.successes,
                              "episodes": c.episodes, "final_successes": c.final_successes,
                              "final_episodes": c.final_episodes} for c in pool]}
    _write_selected(best, out, {"selection": {k: v for k, v in record.items() if k != "candidates"}})
    atomic_write_bytes(selection_outputs(runs, out)[-1], json.dumps(record, indent=1).encode())
    return best, pool


def policy_stem(runs: Sequence[str | Path], out: str | Path | None) -> Path:
    """The selected policy's path without suffix (default ``<first run>/selected_policy``), refused before any
    scoring where it names no file: an empty one would fail only at the write, and a folder's would put the
    policy beside the folder, not in it."""
    if out is None:
        return Path(runs[0]) / SELECTED_POLICY
    if Path(out).name in ("", ".."):  # '', '.', '/', '..': a folder's name, or none
        raise ValueError(f"--out {str(out)!r} names no file; give a policy path without suffix")
    if Path(out).is_dir():
        raise ValueError(f"--out {str(out)!r} is a folder; give a policy path without suffix, e.g. "
                         f"{str(Path(out) / SELECTED_POLICY)!r}")
    return Path(out)


def selection_outputs(runs: Sequence[str | Path], out: str | Path | None) -> list[Path]:
    """Every file ``select_policy`` writes (the policy's sidecar and weights, ``_write_selected``; then the scores
    beside them), so that a caller can check them all before the scoring."""
    stem = policy_stem(runs, out)
    return [stem.with_suffix(".json"), stem.with_suffix(".safetensors"), stem.parent / SELECTION_FILE]


def _write_selected(best: Candidate, out: Path, extra: dict[str, Any]) -> Path:
    if best.path.is_dir():
        return export_policy(best.path, out, extra=extra)
    meta, agent = load_policy(best.path)
    return write_policy(out, agent, config=meta["config"], counters=meta["counters"],
                        agent_hparams=meta["agent_hparams"], ger=meta.get("ger"), source=str(best.path),
                        extra={**meta.get("extra", {}), **extra})
