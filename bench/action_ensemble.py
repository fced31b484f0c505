"""Does averaging the greedy actions of several trained policies (an ensemble of independently trained
actors) grasp more than each of them alone? A post-hoc measurement for the shipped-policy goal: the
ensemble is fixed before it plays (the policies given on the command line), so scoring it on the
evaluation scenes of `kuka_rl evaluate` (exact physics, the same scenes for every policy) selects nothing.

    python bench/action_ensemble.py POLICY.json POLICY.json ... --split default --episodes 200 [--each]

Continuous actors only (TD3, DDPG, SAC): a mean of Q-network argmaxes is no action. ``--each`` also plays
every member alone on the same scenes.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kuka_rl.envs.objects import OBJECT_SETS  # noqa: E402
from kuka_rl.training.common import sim_feature_names  # noqa: E402
from kuka_rl.training.evaluate import EvalResult, evaluate_policy, greedy_policy, load_acting_policy  # noqa: E402


def ensemble_policy(paths: list[str]):
    """(config, act, reset): the members' greedy actions averaged; the first member's config builds the env."""
    return _averaged([load_acting_policy(path) for path in paths])


def _averaged(members: list[tuple]):
    """``ensemble_policy`` of members already loaded (``load_acting_policy`` triples)."""
    features = {(sim_feature_names(config), config.sim.height_hack) for config, _, _ in members}
    if any(agent.name not in ("td3", "ddpg", "sac") for _, agent, _ in members):
        raise ValueError("an action average needs continuous actors (td3, ddpg, sac); got "
                         f"{sorted({agent.name for _, agent, _ in members})}")
    if len(features) > 1:
        raise ValueError("the policies see different observation features or height hacks; they cannot share "
                         "one env")
    acts = [greedy_policy(config, agent) for config, agent, _ in members]

    def act(obs: np.ndarray) -> np.ndarray:
        return np.mean([np.asarray(member(obs), dtype=np.float64) for member in acts], axis=0)

    def reset() -> None:
        for _, agent, _ in members:
            agent.reset()

    return members[0][0], act, reset


def score(members: list[tuple], split: str, episodes: int, seed: int) -> EvalResult:
    config, act, reset = _averaged(members)
    return evaluate_policy(config, act, split, episodes, seed, reset=reset)


def line(name: str, result: EvalResult, seconds: float) -> str:
    low, high = result.interval
    return (f"{name}: {result.successes}/{result.episodes} = {result.success_rate:.3f} [{low:.3f}, {high:.3f}]"
            f" ({seconds:.0f} s)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("policies", nargs="+", help="exported policies (.json / .safetensors) or checkpoints")
    parser.add_argument("--split", default="default", choices=OBJECT_SETS)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed, as `kuka_rl evaluate --seed`")
    parser.add_argument("--each", action="store_true", help="also play every member alone on the same scenes")
    args = parser.parse_args(argv)
    if args.episodes < 1 or len(args.policies) < 2:
        parser.error("give >= 2 policies and --episodes >= 1")
    torch.set_num_threads(1)
    try:
        members = [load_acting_policy(path) for path in args.policies]
        _averaged(members)  # fail on bad members before any episode
    except (ValueError, OSError) as error:
        parser.error(str(error))
    print(f"{len(args.policies)} policies, {args.episodes} exact-physics evaluation episodes on the "
          f"{args.split!r} objects, seed {args.seed}")
    groups = ([[i] for i in range(len(members))] if args.each else []) + [list(range(len(members)))]
    for group in groups:
        start = time.monotonic()
        result = score([members[i] for i in group], args.split, args.episodes, args.seed)
        name = f"alone {args.policies[group[0]]}" if len(group) == 1 else f"average of {len(group)}"
        print(line(name, result, time.monotonic() - start), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
