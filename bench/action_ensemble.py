"""Does averaging the greedy actions of several trained policies (an ensemble of independently trained
actors) grasp more than each of them alone? A post-hoc measurement for the shipped-policy goal: the
ensemble is fixed before it plays (the policies given on the command line), so scoring it on the
evaluation scenes of `kuka_rl evaluate` (exact physics, the same scenes for every policy) selects nothing.

    python bench/action_ensemble.py POLICY.json POLICY.json ... --split default --episodes 200 [--each]
                                    [--medoid] [--critics RUN RUN ...]

Continuous actors only (TD3, DDPG, SAC): a mean of Q-network argmaxes is no action. ``--each`` also plays
every member alone on the same scenes and counts how far their misses overlap (scenes missed by any member, by
at least half, by all): misses shared by all are the scenes' difficulty, the rest each policy's own.
``--medoid`` plays the member action nearest the others (the least summed distance): a per-step majority, which a
mean of two modes is not. ``--critics`` (TD3 training checkpoints, whose twin critics an exported policy lacks)
plays another ensemble: at each step the member action that the critics score highest, the mean over critics of
min(Q1, Q2), is taken (a mixture of experts with the critics as the gate).
"""

from __future__ import annotations

import argparse
import functools
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kuka_rl.checkpoint import CheckpointError, is_policy_file  # noqa: E402
from kuka_rl.envs.objects import OBJECT_SETS  # noqa: E402
from kuka_rl.training.common import sim_feature_names  # noqa: E402
from kuka_rl.training.evaluate import EvalResult, evaluate_policy, greedy_policy, load_acting_policy  # noqa: E402


def ensemble_policy(paths: list[str]):
    """(config, act, reset): the members' greedy actions averaged; the first member's config builds the env."""
    return _averaged([load_acting_policy(path) for path in paths])


def _shared_env(members: list[tuple]):
    """(config, reset) of members that can play one env together (continuous actors, the same features): the
    first member's config builds the env; every gate below starts here."""
    features = {(sim_feature_names(config), config.sim.height_hack) for config, _, _ in members}
    if any(agent.name not in ("td3", "ddpg", "sac") for _, agent, _ in members):
        raise ValueError("an action average needs continuous actors (td3, ddpg, sac); got "
                         f"{sorted({agent.name for _, agent, _ in members})}")
    if len(features) > 1:
        raise ValueError("the policies see different observation features or height hacks; they cannot share "
                         "one env")

    def reset() -> None:
        for _, agent, _ in members:
            agent.reset()

    return members[0][0], reset


def _per_step(members: list[tuple], combine):
    """(config, act, reset): each step ``combine`` of the members' greedy actions."""
    config, reset = _shared_env(members)
    acts = [greedy_policy(c, agent) for c, agent, _ in members]

    def act(obs: np.ndarray) -> np.ndarray:
        return combine([member(obs) for member in acts])

    return config, act, reset


def _mean_action(actions: list) -> np.ndarray:
    # float32, as every agent acts: the env computes the step in the action's dtype, and a grasp is chaotic
    # enough that float64 actions change outcomes (a member alone then plays as `kuka_rl evaluate` does)
    return np.mean([np.asarray(a, dtype=np.float64) for a in actions], axis=0).astype(np.float32)


def _averaged(members: list[tuple]):
    """``ensemble_policy`` of members already loaded (``load_acting_policy`` triples)."""
    return _per_step(members, _mean_action)


def load_critics(paths: list[str], config) -> list:
    """The twin critics of TD3 training checkpoints that see the members' features."""
    critics = []
    for path in paths:
        if is_policy_file(path):
            raise ValueError(f"{path}: an exported policy has no critic; --critics takes TD3 training checkpoints")
        critic_config, agent, _ = load_acting_policy(path)
        if agent.name != "td3":
            raise ValueError(f"{path}: --critics takes TD3 training checkpoints (an exported policy has no critic)")
        if sim_feature_names(critic_config) != sim_feature_names(config):
            raise ValueError(f"{path}: its critic sees other observation features than the members")
        critics.append(agent.critic)
    return critics


def _critics_pick(members: list[tuple], critics: list):
    """(config, act, reset): each step the member action the critics' mean min(Q1, Q2) scores highest."""
    config, reset = _shared_env(members)
    actors = [agent.actor for _, agent, _ in members]

    @torch.no_grad()
    def act(obs: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(1, -1)
        candidates = torch.cat([actor(x) for actor in actors])
        states = x.expand(len(candidates), -1)
        q = torch.stack([torch.minimum(*critic(states, candidates)).reshape(-1) for critic in critics]).mean(0)
        return candidates[int(torch.argmax(q))].numpy()

    return config, act, reset


def medoid_action(actions: np.ndarray) -> np.ndarray:
    """The row of ``actions`` (members x action dims) with the least summed distance to the other rows."""
    distances = np.linalg.norm(actions[:, None, :] - actions[None, :, :], axis=-1).sum(axis=1)
    return actions[int(np.argmin(distances))]


def _medoid(members: list[tuple]):
    """(config, act, reset): each step the member action nearest the others."""
    return _per_step(members, lambda actions: medoid_action(np.stack([np.asarray(a, dtype=np.float32)
                                                                      for a in actions])))


def score(members: list[tuple], split: str, episodes: int, seed: int, gate=_averaged) -> EvalResult:
    """The ensemble ``gate(members)`` builds (``_averaged``, ``_medoid``, a ``_critics_pick`` with its critics) on
    `kuka_rl evaluate`'s scenes."""
    config, act, reset = gate(members)
    return evaluate_policy(config, act, split, episodes, seed, reset=reset)


def miss_overlap(results: list[EvalResult]) -> str:
    """How the members' missed scenes overlap: by any, by at least half, by all."""
    misses = np.array([[not success for success in r.outcomes] for r in results])
    per_scene = misses.sum(axis=0)
    return (f"members' misses: {int((per_scene > 0).sum())} scenes missed by any, "
            f"{int((2 * per_scene >= len(results)).sum())} by at least half, {int((per_scene == len(results)).sum())} "
            f"by all {len(results)}")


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
    parser.add_argument("--medoid", action="store_true", help="also play the member action nearest the others")
    parser.add_argument("--critics", nargs="+", default=[], metavar="CHECKPOINT",
                        help="TD3 training checkpoints: also play the member action their critics score highest")
    args = parser.parse_args(argv)
    if args.episodes < 1 or len(args.policies) < 2:
        parser.error("give >= 2 policies and --episodes >= 1")
    torch.set_num_threads(1)
    try:
        members = [load_acting_policy(path) for path in args.policies]
        _shared_env(members)  # fail on bad members before any episode
        critics = load_critics(args.critics, members[0][0])
        if critics and any(agent.name != "td3" for _, agent, _ in members):
            raise ValueError("--critics scores TD3 members' actions; give TD3 policies")
    except (ValueError, OSError, CheckpointError) as error:
        parser.error(str(error))
    print(f"{len(args.policies)} policies, {args.episodes} exact-physics evaluation episodes on the "
          f"{args.split!r} objects, seed {args.seed}")
    alone = []
    for i in range(len(members)) if args.each else ():
        start = time.monotonic()
        alone.append(score([members[i]], args.split, args.episodes, args.seed))  # the mean of one: the member
        print(line(f"alone {args.policies[i]}", alone[-1], time.monotonic() - start), flush=True)
    if alone:
        print(miss_overlap(alone), flush=True)
    plays = [(f"average of {len(members)}", _averaged)]
    plays += [(f"medoid of {len(members)}", _medoid)] if args.medoid else []
    plays += [(f"critics' pick of {len(members)} ({len(critics)} critics)",
               functools.partial(_critics_pick, critics=critics))] if critics else []
    for name, gate in plays:
        start = time.monotonic()
        result = score(members, args.split, args.episodes, args.seed, gate)
        print(line(name, result, time.monotonic() - start), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
