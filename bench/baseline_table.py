"""The recipe against baselines (docs/results.md "Against Stable-Baselines3") from archived run folders.

    python bench/baseline_table.py --group recipe docs/results/curves/recipe_mix/recipe/seed* \
        --group "SB3 TD3" docs/results/curves/sb3_mix/td3/seed* --group "SB3 SAC" docs/results/curves/sb3_mix/sac/seed*

Each folder holds a progress.csv (or progress.csv.gz, as `kuka_rl archive` keeps it) and eval_default.json /
eval_test.json (`kuka_rl evaluate --json`, or bench/sb3_baselines.py). Prints two markdown tables: one row per
run (training success by 100-episode block, episodes to a running 100-episode training success of 50 % / 90 %,
greedy success with its Wilson interval on each object set, training wall-clock = the last ``wall_s``), then the
mean +- sd over seeds per group with the first group minus each other one (Welch 95 % interval over seeds,
kuka_rl.experiment.difference_interval) and the mean episodes to 90 % over the seeds that reached it.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kuka_rl import experiment  # noqa: E402
from kuka_rl.experiment import WINDOW, difference_interval, episodes_to_reach  # noqa: E402

SPLITS = {"default": "training objects", "test": "held-out objects"}


def read_progress(folder: Path) -> list[dict[str, str]]:
    """The run's progress rows, from progress.csv or its gzip archive."""
    try:
        return experiment.read_progress(folder)
    except ValueError as error:
        raise SystemExit(f"{folder}: {error}") from None


def run_summary(folder: Path) -> dict:
    """What one row of the per-run table needs."""
    rows = read_progress(folder)
    successes = [float(r["success"]) for r in rows]
    blocks = [sum(successes[i:i + WINDOW]) / len(successes[i:i + WINDOW]) for i in range(0, len(successes), WINDOW)]
    evals = {}
    for split in SPLITS:
        path = folder / f"eval_{split}.json"
        if path.exists():
            evals[split] = json.loads(path.read_text())
    return {"folder": str(folder), "episodes": len(rows), "blocks": blocks,
            "to_50": episodes_to_reach(successes, 0.5), "to_90": episodes_to_reach(successes, 0.9),
            "evals": evals, "wall_s": float(rows[-1]["wall_s"]) if rows else 0.0}


def _reached(value: int | None) -> str:
    return "never" if value is None else str(value)


def _rate(evaluation: dict | None) -> str:
    if evaluation is None:
        return "-"
    low, high = evaluation["interval_95"]
    return f"{evaluation['success_rate']:.3f} [{low:.3f}, {high:.3f}]"


def run_rows(groups: dict[str, list[dict]]) -> list[str]:
    lines = ["| group | run | training success by 100-episode block (with exploration) | running 100-episode "
             "training success first >= 50 % / >= 90 % | " + " | ".join(SPLITS.values()) + " | training wall-clock |",
             "|---|---|---|---|" + "---|" * len(SPLITS) + "---|"]
    for name, runs in groups.items():
        for run in runs:
            blocks = " ".join(f"{b:.2f}" for b in run["blocks"])
            rates = " | ".join(_rate(run["evals"].get(split)) for split in SPLITS)
            lines.append(f"| {name} | {Path(run['folder']).name} | {blocks} | {_reached(run['to_50'])} / "
                         f"{_reached(run['to_90'])} | {rates} | {run['wall_s']:.0f} s |")
    return lines


def split_rates(runs: list[dict], split: str) -> list[float]:
    return [float(run["evals"][split]["success_rate"]) for run in runs if split in run["evals"]]


def _mean_sd(rates: list[float]) -> str:
    if not rates:
        return "-"
    sd = statistics.stdev(rates) if len(rates) > 1 else 0.0
    return f"{statistics.fmean(rates):.3f} ± {sd:.3f}"


def summary_rows(groups: dict[str, list[dict]]) -> list[str]:
    first, reference = next(iter(groups.items()))
    lines = ["| mean ± sd over seeds | " + " | ".join(f"{label} ({first} minus it [Welch 95 %])"
                                                       for label in SPLITS.values()) + " | episodes to 90 % training "
             "success (seeds that reached it) |", "|---|" + "---|" * len(SPLITS) + "---|"]
    for name, runs in groups.items():
        cells = [name]
        for split in SPLITS:
            rates, cell = split_rates(runs, split), _mean_sd(split_rates(runs, split))
            ref = split_rates(reference, split)
            if name != first and len(rates) >= 2 and len(ref) >= 2:
                diff, low, high = difference_interval(rates, ref)
                cell += f" ({diff:+.3f} [{low:+.3f}, {high:+.3f}])"
            cells.append(cell)
        reached = [run["to_90"] for run in runs if run["to_90"] is not None]
        cells.append("never" if not reached else f"{statistics.fmean(reached):.0f}")
        cells[-1] += f" ({len(reached)} of {len(runs)})"
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def parse_groups(argv: list[str] | None) -> dict[str, list[Path]]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--group", nargs="+", action="append", required=True, metavar=("NAME", "FOLDER"),
                        help="a group name, then its run folders (the first group is the one compared)")
    args = parser.parse_args(argv)
    groups: dict[str, list[Path]] = {}
    for name, *folders in args.group:
        if not folders:
            parser.error(f"--group {name}: no run folders")
        if name in groups:
            parser.error(f"--group {name} given twice")
        missing = [f for f in folders if not Path(f).is_dir()]
        if missing:
            parser.error(f"--group {name}: not a folder: {', '.join(missing)}")
        groups[name] = [Path(f) for f in folders]
    return groups


def main(argv: list[str] | None = None) -> int:
    groups = {name: [run_summary(f) for f in folders] for name, folders in parse_groups(argv).items()}
    print("\n".join(run_rows(groups)))
    print()
    print("\n".join(summary_rows(groups)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
