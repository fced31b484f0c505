"""How likely a policy is to meet a per-evaluation-seed goal, given its evaluations so far.

    python bench/goal_odds.py docs/results/curves/shipped_10k/recipe/seed0/eval_test*.json --need 186 [--seeds 3]

A goal such as "at least 186 of 200 on every evaluation seed" is a bet on fresh binomial draws. This pools the
given `kuka_rl evaluate` JSONs (one policy, one object set), treats the success rate as unknown with a uniform prior
(posterior Beta(successes + 1, failures + 1)) and prints the chance that one more evaluation of the same size meets
``--need``, that ``--seeds`` of them all do, and the true rates at which the latter is even and 90 %.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from scipy import stats

GRID = np.linspace(0.0, 1.0, 20_001)  # success rates the posterior is integrated over


def pooled_counts(paths: list[Path]) -> tuple[int, int, int]:
    """(successes, episodes, episodes per evaluation) over evaluation JSONs of one size."""
    successes, sizes = 0, set()
    for path in paths:
        data = json.loads(path.read_text())
        successes += int(data["successes"])
        sizes.add(int(data["episodes"]))
    if len(sizes) != 1:
        raise ValueError(f"the evaluations differ in size ({sorted(sizes)} episodes); give evaluations of one size")
    size = sizes.pop()
    return successes, size * len(paths), size


def chance_all_meet(rate: float | np.ndarray, need: int, size: int, seeds: int) -> float | np.ndarray:
    """P(every one of ``seeds`` evaluations of ``size`` episodes has at least ``need`` successes) at ``rate``."""
    return stats.binom.sf(need - 1, size, rate) ** seeds


def predictive_chance(successes: int, episodes: int, need: int, size: int, seeds: int) -> float:
    """``chance_all_meet`` averaged over the Beta posterior of the rate (the rate shared by the fresh draws)."""
    weights = stats.beta.pdf(GRID, successes + 1, episodes - successes + 1)
    return float(np.sum(weights * chance_all_meet(GRID, need, size, seeds)) / np.sum(weights))


def rate_for_chance(chance: float, need: int, size: int, seeds: int) -> float:
    """The lowest true rate at which ``seeds`` fresh evaluations all meet ``need`` with probability ``chance``."""
    return float(GRID[np.argmax(chance_all_meet(GRID, need, size, seeds) >= chance)])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("evaluations", nargs="+", type=Path, help="kuka_rl evaluate --json files of one policy and set")
    parser.add_argument("--need", type=int, required=True, help="successes each evaluation must reach")
    parser.add_argument("--seeds", type=int, default=3, help="fresh evaluations that must all reach it (default 3)")
    args = parser.parse_args(argv)
    try:
        successes, episodes, size = pooled_counts(args.evaluations)
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as error:
        parser.error(str(error))
    if not 0 < args.need <= size or args.seeds < 1:
        parser.error(f"--need must be in 1..{size} and --seeds at least 1")
    rate = successes / episodes
    print(f"pooled: {successes}/{episodes} = {rate:.3f}; goal: >= {args.need}/{size} on each of {args.seeds}")
    print(f"at the pooled rate: one evaluation meets it with p = {chance_all_meet(rate, args.need, size, 1):.2f}, "
          f"all {args.seeds} with p = {chance_all_meet(rate, args.need, size, args.seeds):.2f}")
    print(f"over the rate's posterior: one with p = {predictive_chance(successes, episodes, args.need, size, 1):.2f}, "
          f"all {args.seeds} with p = {predictive_chance(successes, episodes, args.need, size, args.seeds):.2f}")
    print(f"true rate needed for all {args.seeds}: {rate_for_chance(0.5, args.need, size, args.seeds):.3f} "
          f"(even odds), {rate_for_chance(0.9, args.need, size, args.seeds):.3f} (90 %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
