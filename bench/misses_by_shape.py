"""Which objects does a policy miss? Evaluation records pooled per object and grouped by the object's shape.

    python bench/misses_by_shape.py docs/results/curves/shipped/recipe/seed0/eval_test*.json ...

Reads the ``per_object`` counts (object id -> [successes, episodes]) of `kuka_rl evaluate` records (each run
folder's eval_<split>*.json), pools them over the files, and prints the objects missed most, then the miss rate by
quartile of each side of the object's mesh box (its three extents sorted: smallest, middle, largest). A mesh lies
on its largest face after the drop, so the smallest extent is about its height: the quartiles say whether flat or
small objects are the ones missed, which the top-down footprint and silhouette features cannot see.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kuka_rl.envs.objects import object_extents  # noqa: E402

SIDES = ("smallest", "middle", "largest")


def pooled_counts(paths: list[str]) -> tuple[Counter, Counter]:
    """(episodes, misses) per object id over the evaluation records ``paths``."""
    episodes, misses = Counter(), Counter()
    for path in paths:
        try:
            record = json.loads(Path(path).read_text())
        except (OSError, ValueError) as error:
            raise SystemExit(f"{path}: cannot read an evaluation record ({error})") from None
        per_object = record.get("per_object") if isinstance(record, dict) else None
        if not isinstance(per_object, dict):
            raise SystemExit(f"{path}: not an evaluation record (no per_object counts)")
        for object_id, counts in per_object.items():
            try:
                successes, n = (int(v) for v in counts)
                key = int(object_id)
            except (TypeError, ValueError):
                raise SystemExit(f"{path}: object {object_id!r} has counts {counts!r}, expected "
                                 "[successes, episodes]") from None
            if not 0 <= successes <= n:
                raise SystemExit(f"{path}: object {object_id}: {successes} successes of {n} episodes")
            episodes[key] += n
            misses[key] += n - successes
    return episodes, misses


def sorted_extents(object_id: int) -> np.ndarray | None:
    """The mesh box's three sides (m), smallest first; None for a mesh without finite vertices."""
    try:
        extents = object_extents(object_id)
    except OSError:
        raise SystemExit(f"object {object_id}: no random_urdfs mesh of that id") from None
    return None if extents is None else np.array(extents)


def quartile_table(episodes: Counter, misses: Counter, extents: dict[int, np.ndarray | None]) -> list[str]:
    """Miss rate per quartile of each sorted side, over the objects the records saw (``extents``: theirs)."""
    ids = [i for i in episodes if extents[i] is not None]
    sides = np.array([extents[i] for i in ids])
    n = np.array([episodes[i] for i in ids])
    m = np.array([misses[i] for i in ids])
    lines = []
    for column, side in enumerate(SIDES):
        values = sides[:, column]
        edges = np.quantile(values, [0.0, 0.25, 0.5, 0.75, 1.0])
        cells = []
        for k, (low, high) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
            inside = (values >= low) & ((values < high) if k < 3 else (values <= high))
            cells.append(f"{100 * low:.1f}-{100 * high:.1f} cm: {m[inside].sum()}/{n[inside].sum()} "
                         f"= {m[inside].sum() / max(1, n[inside].sum()):.3f}")
        lines.append(f"{side} side: " + "; ".join(cells))
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("records", nargs="+", help="evaluation records (eval_<split>*.json)")
    parser.add_argument("--top", type=int, default=10, help="objects missed most to list")
    args = parser.parse_args(argv)
    if args.top < 0:
        parser.error("--top must be >= 0")
    episodes, misses = pooled_counts(args.records)
    if not episodes:
        raise SystemExit("the records hold no episodes")
    extents = {object_id: sorted_extents(object_id) for object_id in episodes}  # each mesh read once
    total, missed = sum(episodes.values()), sum(misses.values())
    print(f"{len(args.records)} records, {len(episodes)} objects, {missed}/{total} episodes missed")
    for object_id, count in misses.most_common(args.top):
        size = extents[object_id]
        size = "no finite vertices" if size is None else " x ".join(f"{100 * v:.1f}" for v in size) + " cm"
        print(f"  object {object_id:4d}: missed {count}/{episodes[object_id]}  ({size})")
    for line in quartile_table(episodes, misses, extents):
        print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
