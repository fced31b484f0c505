"""The recipe's ablation table (docs/results.md "Ablation") from the experiment runner's results files.

    python bench/ablation_table.py docs/results/recipe.json docs/results/ablation_no_burn_in.json ...

The first file is the full recipe; each other one is the recipe with one ingredient removed (its results.json,
as `kuka_rl experiment FILE` or `kuka_rl experiment FILE --report` writes it). Per variant: finished seeds,
episodes to a running 50 % / 90 % training success (mean over the seeds that reached it), greedy success on
each evaluated object set (mean +- sd over seeds), and the difference from the full recipe with a Welch 95 %
interval over seeds (kuka_rl.experiment.difference_interval). A variant with fewer than 2 finished seeds gets
no interval.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kuka_rl.experiment import difference_interval  # noqa: E402

SPLITS = {"default": "training objects", "test": "held-out objects"}


def seed_rates(results: dict, split: str) -> list[float]:
    """Each finished seed's greedy success on ``split`` (one method per file: the recipe)."""
    (method,) = results["methods"].values()
    return [float(run["eval"][split]["success_rate"]) for run in method["runs"].values()
            if run.get("complete") and split in run.get("eval", {})]


def _episodes(summary: dict, key: str, seeds: int) -> str:
    mean = summary.get(f"{key}_mean")
    reached = summary.get(f"{key}_reached", 0)
    return "never" if mean is None else f"{mean:.0f}" + ("" if reached == seeds else f" ({reached} of {seeds})")


def row(name: str, results: dict, baseline: dict | None) -> str:
    (method,) = results["methods"].values()
    summary, seeds = method["summary"], method["summary"]["seeds_complete"]
    cells = [name, str(seeds), f"{_episodes(summary, 'episodes_to_50', seeds)} / "
                               f"{_episodes(summary, 'episodes_to_90', seeds)}"]
    for split in SPLITS:
        rates = seed_rates(results, split)
        if not rates:
            cells.append("-")
            continue
        mean = sum(rates) / len(rates)
        sd = (sum((r - mean) ** 2 for r in rates) / (len(rates) - 1)) ** 0.5 if len(rates) > 1 else 0.0
        cell = f"{mean:.3f} ± {sd:.3f}"
        base = seed_rates(baseline, split) if baseline else []
        if baseline and len(rates) >= 2 and len(base) >= 2:
            diff, low, high = difference_interval(base, rates)
            cell += f" ({diff:+.3f} [{low:+.3f}, {high:+.3f}])"
        cells.append(cell)
    return "| " + " | ".join(cells) + " |"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="+", type=Path, help="the full recipe's results.json, then the ablations'")
    args = parser.parse_args()
    loaded = [(path.stem, json.loads(path.read_text())) for path in args.files]
    print("| variant | finished seeds | episodes to 50 % / 90 % training success | "
          + " | ".join(f"{label} (difference from the recipe [95 %])" for label in SPLITS.values()) + " |")
    print("|---|---|---|" + "---|" * len(SPLITS))
    baseline = loaded[0][1]
    for index, (name, results) in enumerate(loaded):
        print(row(name, results, None if index == 0 else baseline))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
