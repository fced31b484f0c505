"""The report's claims, tested on the 10,000-episode study (config/experiments/report10k.yaml).

    python bench/report_claims.py [--runs runs/experiments/report10k docs/results/curves/report10k] [--last 1000]
        [--json FILE]

For each run that finished its budget it takes the training success over the last ``--last`` episodes
(with exploration, as the report's curves) and the greedy evaluation on the training objects; per claim
it prints the statistic over seeds with a 95 % interval (Welch's t for a difference of means, Student's
t for one method) and a verdict:

- "A above B": **holds** if the interval of mean(A) - mean(B) is above 0, **does not hold** if it is
  below 0, else **undecided**;
- "near x" / "about equal": **holds** if the interval lies within +-TOLERANCE of x (of 0), **does not
  hold** if it lies wholly outside, else **undecided**;
- "above x": **holds** if the interval is above x, **does not hold** if below, else **undecided**.

A claim whose methods have fewer than 2 finished seeds is **pending**.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kuka_rl.curves import open_progress  # noqa: E402
from kuka_rl.experiment import difference_interval, mean_interval  # noqa: E402

TOLERANCE = 0.10
BUDGET = 10_000
CLAIMS = [  # (text, kind, a, b): "above" b over a; "equal" b vs a; "near"/"exceeds": a against the number b
    ("Double DQN + PER above Double DQN", "above", "ddqn", "ddqn_per"),
    ("continuous above discrete (DDPG above Double DQN)", "above", "ddqn", "ddpg"),
    ("DDPG near 0.65 (the report: by 15,000 episodes; here at 10,000)", "near", "ddpg", 0.65),
    ("DDPG + PER above DDPG", "above", "ddpg", "ddpg_per"),
    ("DDPG + HER about equal to DDPG", "equal", "ddpg", "ddpg_her"),
    ("DDPG + PER + GER above DDPG + PER", "above", "ddpg_per", "ddpg_per_ger"),
    ("DDPG + PER + GER above DDPG", "above", "ddpg", "ddpg_per_ger"),
    ("DDPG + PER + GER above 0.9", "exceeds", "ddpg_per_ger", 0.9),
]


def _finished_success(run: Path) -> list[int] | None:
    """The run's first BUDGET episodes' success (a run folder or its archive), None if it has fewer."""
    try:
        with open_progress(run) as f:
            success = [int(r["success"]) for r in csv.DictReader(f)][:BUDGET]
    except (OSError, ValueError, EOFError):
        return None
    return success if len(success) >= BUDGET else None


def run_values(roots: list[Path], method: str, last: int) -> dict[str, list[float]]:
    """Per finished seed: training success over the last ``last`` episodes, greedy success (training objects).
    A seed comes from the first of ``roots`` (run folders, then archives) where it has finished."""
    train, greedy = [], []
    seeds = sorted({p.name for root in roots for p in (root / method).glob("seed*") if p.is_dir()})
    for seed in seeds:
        for run in (root / method / seed for root in roots):
            if (success := _finished_success(run)) is not None:
                break
        else:
            continue
        train.append(sum(success[-last:]) / last)
        try:
            greedy.append(json.loads((run / "eval_default.json").read_text())["success_rate"])
        except (OSError, ValueError, KeyError):
            pass
    return {"train": train, "greedy": greedy}


def verdict(kind: str, low: float, high: float, target: float = 0.0) -> str:
    if kind == "above" or kind == "exceeds":
        return "holds" if low > target else "does not hold" if high < target else "undecided"
    inside = target - TOLERANCE <= low and high <= target + TOLERANCE
    outside = high < target - TOLERANCE or low > target + TOLERANCE
    return "holds" if inside else "does not hold" if outside else "undecided"


def judge(claim: tuple, values: dict[str, dict[str, list[float]]], metric: str) -> dict:
    text, kind, a, b = claim
    if kind in ("near", "exceeds"):
        sample = values[a][metric]
        if len(sample) < 2:
            return {"claim": text, "verdict": "pending", "seeds": len(sample)}
        mean, low, high = mean_interval(sample)
        return {"claim": text, "statistic": f"mean {a}", "value": mean, "low": low, "high": high,
                "seeds": len(sample), "verdict": verdict(kind, low, high, b)}
    first, second = values[a][metric], values[b][metric]
    if len(first) < 2 or len(second) < 2:
        return {"claim": text, "verdict": "pending", "seeds": min(len(first), len(second))}
    diff, low, high = difference_interval(first, second)
    return {"claim": text, "statistic": f"{b} - {a}", "value": diff, "low": low, "high": high,
            "seeds": min(len(first), len(second)), "verdict": verdict(kind, low, high)}


def markdown(rows: list[dict], greedy: list[dict], last: int) -> str:
    lines = [f"| claim | statistic | training success, last {last:,} episodes: value [95 % interval] | verdict | "
             "greedy, training objects: value [95 % interval] | verdict |", "|---|---|---|---|---|---|"]
    for row, g in zip(rows, greedy, strict=True):
        def cell(r: dict) -> str:
            return "pending" if r["verdict"] == "pending" else f"{r['value']:+.3f} [{r['low']:+.3f}, {r['high']:+.3f}]"
        lines.append(f"| {row['claim']} | {row.get('statistic', '')} | {cell(row)} | **{row['verdict']}** | "
                     f"{cell(g)} | **{g['verdict']}** |")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=Path, nargs="+",
                        default=[Path("runs/experiments/report10k"), Path("docs/results/curves/report10k")],
                        help="run folders' root, then archives (a seed counts from the first that finished it)")
    parser.add_argument("--last", type=int, default=1000, help="training episodes at the end of each run")
    parser.add_argument("--json", type=Path, default=None, help="also write the verdicts here")
    args = parser.parse_args()
    methods = {m for _, _, a, b in CLAIMS for m in (a, b) if isinstance(m, str)}
    values = {m: run_values(args.runs, m, args.last) for m in sorted(methods)}
    rows = [judge(c, values, "train") for c in CLAIMS]
    greedy = [judge(c, values, "greedy") for c in CLAIMS]
    print(markdown(rows, greedy, args.last))
    if args.json:
        args.json.write_text(json.dumps({"last": args.last, "tolerance": TOLERANCE, "values": values,
                                         "training": rows, "greedy": greedy}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
