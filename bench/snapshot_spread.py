"""Do a run's policy snapshots differ on the evaluation objects, or only by the draw? And does selection see it?

    python bench/snapshot_spread.py RUN --split test --seed 9 --last 30 --out DIR [--workers 2]

Evaluates each of the run's last ``--last`` snapshots greedily on the same 200 exact-physics scenes
(`kuka_rl evaluate`'s, `--split`, `--seed`; one record per snapshot in ``--out``, reused when rerun, so an
interrupted bench resumes), then prints the spread of their success counts against the binomial spread that
sampling alone gives at their pooled rate, and the correlation of the counts with the validation scores of the
run's selection (RUN/selection.json), where it has them. Snapshots that all score within the binomial spread
on common scenes are one policy as far as these scenes can tell: choosing among them (on any number of validation
episodes) cannot move the evaluation rate. A diagnostic, on scenes no shipped choice is made on: its seed should
be one the documented evaluations do not use.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

def snapshots(run: Path, last: int) -> list[tuple[int, Path]]:
    """(episode, sidecar path) of the run's last ``last`` snapshots, oldest first."""
    from kuka_rl.training.selection import snapshots as run_snapshots

    try:
        found = [(c.episode, c.path) for c in run_snapshots(run)]
    except ValueError as error:
        raise SystemExit(str(error)) from None
    if not found:
        raise SystemExit(f"{run}: no snapshots in {run / 'snapshots'} (was learner_node.snapshot_every set?)")
    return found[-last:]


def record_path(out: Path, split: str, episode: int, seed: int) -> Path:
    return out / f"{split}_{episode:07d}_seed{seed}.json"


def evaluated(path: Path, split: str, episodes: int, seed: int, workers: int, out: Path, episode: int) -> int:
    """Successes of the snapshot at ``path``: its record in ``out`` if one matches, else a fresh evaluation."""
    target = record_path(out, split, episode, seed)
    if target.exists():
        record = json.loads(target.read_text())
        if (record.get("checkpoint"), record.get("split"), record.get("seed"), record.get("episodes")) == (
                str(path), split, seed, episodes):  # this snapshot's, on these scenes: else evaluate again
            return int(record["successes"])
    from kuka_rl.training.evaluate import evaluate, write_eval_record

    result = evaluate(path, split=split, episodes=episodes, seed=seed, workers=workers)
    write_eval_record(target, path, split, seed, result)
    return int(result.successes)


def validation_scores(run: Path) -> dict[int, int]:
    """Episode -> validation successes of the run's selection, if it has one."""
    path = run / "selection.json"
    if not path.exists():
        return {}
    return {int(c["episode"]): int(c["successes"]) for c in json.loads(path.read_text()).get("candidates", [])}


def spread(counts: list[int], episodes: int) -> dict[str, float]:
    """Observed spread of the counts and the binomial one at their pooled rate (independent draws; common scenes
    make the sampling spread smaller, so an observed sd at or under it shows no difference between snapshots)."""
    rate = sum(counts) / (episodes * len(counts))
    return {"min": min(counts), "max": max(counts), "mean": statistics.mean(counts),
            "sd": statistics.stdev(counts) if len(counts) > 1 else 0.0,
            "binomial_sd": math.sqrt(episodes * rate * (1 - rate)), "pooled_rate": rate}


def correlation(xs: list[float], ys: list[float]) -> float:
    try:
        return statistics.correlation(xs, ys)
    except statistics.StatisticsError:  # a constant series: no correlation to speak of
        return math.nan


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("run", type=Path, help="run directory with snapshots/")
    parser.add_argument("--split", default="test", choices=("default", "train100", "train", "test"))
    parser.add_argument("--seed", type=int, default=9, help="evaluation seed (pick one the docs' numbers do not use)")
    parser.add_argument("--last", type=int, default=30, help="the run's last N snapshots")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, required=True, help="folder of the per-snapshot records (reused)")
    args = parser.parse_args(argv)
    if min(args.last, args.episodes, args.workers) < 1 or args.seed < 0:
        parser.error("--last, --episodes and --workers must be >= 1, --seed >= 0")
    if args.out.exists() and not args.out.is_dir():
        parser.error(f"--out {args.out} is not a folder")
    chosen = snapshots(args.run, args.last)
    args.out.mkdir(parents=True, exist_ok=True)
    validation = validation_scores(args.run)
    counts = []
    for episode, path in chosen:
        counts.append(evaluated(path, args.split, args.episodes, args.seed, args.workers, args.out, episode))
        score = f", validation {validation[episode]}" if episode in validation else ""
        print(f"snapshot {episode}: {counts[-1]}/{args.episodes}{score}", flush=True)
    s = spread(counts, args.episodes)
    print(f"\n{len(counts)} snapshots, episodes {chosen[0][0]}-{chosen[-1][0]}, {args.split} objects, evaluation seed "
          f"{args.seed}: {s['min']}-{s['max']} of {args.episodes}, mean {s['mean']:.1f}, sd {s['sd']:.2f} "
          f"(binomial at the pooled rate {s['pooled_rate']:.3f}: {s['binomial_sd']:.2f})")
    paired = [(c, validation[e]) for c, (e, _) in zip(counts, chosen, strict=True) if e in validation]
    if len(paired) > 2:
        r = correlation([float(c) for c, _ in paired], [float(v) for _, v in paired])
        print(f"correlation with the selection's validation scores ({len(paired)} snapshots): {r:+.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
