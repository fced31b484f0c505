"""Does averaging a run's last policy snapshots (stochastic weight averaging, Izmailov et al. 2018) grasp more
than its last snapshot? Scored as `kuka_rl select` scores candidates: greedily, in the run's training physics,
on validation scenes (never training, burn-in or evaluation scenes), here of the 900 training-split objects
by default, so the held-out objects play no part.

    python bench/snapshot_averaging.py runs/experiments/recipe/recipe/seed0 --last 1 3 5 8 --episodes 300 \
        [--end 2700] [--save DIR]

``--last 1`` is the last snapshot alone (the baseline); every K scores the same scenes. ``--end`` ends the
averaged snapshots at that episode's instead of the run's last; ``--save`` writes each average as a policy file
(``DIR/average_<first>_<last>.json``) that `kuka_rl evaluate --checkpoint` plays.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kuka_rl.checkpoint import load_policy, write_policy  # noqa: E402
from kuka_rl.envs.physics import wilson_interval  # noqa: E402
from kuka_rl.training.evaluate import acting_config, evaluate_policy, greedy_policy  # noqa: E402
from kuka_rl.training.selection import VALIDATION_SEED_OFFSET, VALIDATION_SPLITS, snapshots  # noqa: E402


def averaged_agent(paths: list[Path]):
    """The last snapshot's agent carrying the mean of every snapshot's policy weights; and its sidecar."""
    states = []
    for path in paths:
        meta, agent = load_policy(path)
        states.append(agent.policy_state_dict())
    agent.load_policy_state_dict({k: torch.stack([s[k].double() for s in states]).mean(0).to(states[0][k].dtype)
                                  for k in states[0]})
    return meta, agent


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="run directory with snapshots/")
    parser.add_argument("--last", type=int, nargs="+", default=[1, 3, 5], help="numbers of last snapshots to average")
    parser.add_argument("--episodes", type=int, default=300, help="validation episodes per average")
    parser.add_argument("--split", default="train", choices=VALIDATION_SPLITS)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--end", type=int, default=None, help="the last snapshot's episode (default: the run's last)")
    parser.add_argument("--save", type=Path, default=None, help="write each average as a policy file here")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    try:
        found = snapshots(args.run)  # by training episode, as `kuka_rl select` finds them
    except ValueError as error:
        parser.error(str(error))
    if args.end is not None:
        if args.end not in [c.episode for c in found]:
            parser.error(f"{args.run} has no snapshot of episode {args.end}")
        found = [c for c in found if c.episode <= args.end]
    paths = [c.path for c in found]
    if not paths or any(k < 1 or k > len(paths) for k in args.last) or args.episodes < 1:
        parser.error(f"{args.run} has {len(paths)} snapshots; --last takes 1..{len(paths)}, --episodes >= 1")
    print(f"{args.run}: {args.episodes} validation episodes on the {args.split!r} objects, seed {args.seed}")
    for k in args.last:
        meta, agent = averaged_agent(paths[-k:])
        config = acting_config(meta["config"], str(paths[-1]))  # as `kuka_rl select` reads it
        result = evaluate_policy(config, greedy_policy(config, agent), args.split, args.episodes, args.seed,
                                 reset=agent.reset, physics=config.sim.physics, seed_offset=VALIDATION_SEED_OFFSET)
        low, high = wilson_interval(result.successes, result.episodes)
        names = f"{paths[-k].stem}..{paths[-1].stem}" if k > 1 else paths[-1].stem
        print(f"last {k:2d} ({names}): {result.successes}/{result.episodes} = "
              f"{result.successes / result.episodes:.3f} [{low:.3f}, {high:.3f}]")
        if args.save is not None:
            args.save.mkdir(parents=True, exist_ok=True)
            out = args.save / f"average_{found[-k].episode}_{found[-1].episode}"
            write_policy(out, agent, config=meta["config"], counters=meta.get("counters") or {},
                         agent_hparams=meta["agent_hparams"], ger=meta.get("ger"), source=str(paths[-1]),
                         extra={"averaged_snapshots": [p.name for p in paths[-k:]]})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
