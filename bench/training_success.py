"""Training success (exploration noise on) of runs over episode ranges, overall and by object group.

    python bench/training_success.py docs/results/curves/shipped/recipe/seed0 ... --ranges 501-3000 [--ranges ...]

Reads each run folder's (or archive's) progress log and prints, per range, the success rate over all episodes,
over those on the ten default objects, on the other flat objects (mesh box's smallest side at most
``kuka_rl.envs.objects.FLAT_SIDE_M``: what ``mix_flat`` draws more often) and on the other objects, with counts.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kuka_rl.envs.objects import DEFAULT_OBJECT_IDS, is_flat_object  # noqa: E402
from kuka_rl.experiment import read_progress  # noqa: E402

GROUPS = ("all", "default", "other flat", "other")


def object_group(object_id: int) -> str:
    if object_id in DEFAULT_OBJECT_IDS:
        return "default"
    return "other flat" if is_flat_object(object_id) else "other"


def range_success(rows: list[dict[str, str]], first: int, last: int) -> dict[str, tuple[int, int]]:
    """(successes, episodes) per group over episodes ``first``..``last`` of a progress log's rows."""
    counts = {group: [0, 0] for group in GROUPS}
    for row in rows:
        if first <= int(row["episode"]) <= last:
            success = int(float(row["success"]))
            for group in ("all", object_group(int(row["object_id"]))):
                counts[group][0] += success
                counts[group][1] += 1
    return {group: (s, n) for group, (s, n) in counts.items()}


def parse_range(text: str) -> tuple[int, int]:
    try:
        first, last = (int(v) for v in text.split("-"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected FIRST-LAST episodes, e.g. 501-3000, got {text!r}") from None
    if not 1 <= first <= last:
        raise argparse.ArgumentTypeError(f"expected 1 <= FIRST <= LAST, got {text!r}")
    return first, last


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run folders or archives with a progress log")
    parser.add_argument("--ranges", type=parse_range, action="append", required=True, metavar="FIRST-LAST")
    args = parser.parse_args(argv)
    for run in args.runs:
        try:  # a missing column or a cut-off row in the log is an error message, not a traceback
            rows = read_progress(run)
            counts = [range_success(rows, first, last) for first, last in args.ranges]
        except (OSError, ValueError, KeyError, TypeError) as error:
            parser.error(f"{run}: unreadable progress log ({type(error).__name__}: {error})")
        for (first, last), by_group in zip(args.ranges, counts, strict=True):
            cells = [f"{group} {s / n:.3f} ({s}/{n})" if n else f"{group} -" for group, (s, n) in by_group.items()]
            print(f"{run} episodes {first}-{last}: " + ", ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
