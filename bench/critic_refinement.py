"""Does letting the critic pick among actions near the actor's grasp more than the actor alone? A post-hoc
measurement for the shipped-policy goal (QT-Opt-style action selection at test time, on a TD3 checkpoint).

    python bench/critic_refinement.py CHECKPOINT --split test --episodes 200 [--seed 0]
                                      [--samples 32 --sigma 0.03] [--workers 2]

At each step the greedy action a0 = mu(s) and ``--samples`` perturbations a0 + sigma * N(0, I) (clipped to the
action box) are scored by the twin critic, min(Q1, Q2), and the best is taken (a0 stays a candidate). The plain
actor plays the same evaluation scenes (`kuka_rl evaluate`'s: exact physics, the same split and seed) first, so
the two lines compare side by side. A training checkpoint is needed: an exported policy has no critic.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kuka_rl.checkpoint import CheckpointError, is_policy_file  # noqa: E402
from kuka_rl.envs.objects import OBJECT_SETS  # noqa: E402
from kuka_rl.training.evaluate import EvalResult, evaluate, evaluate_policy, load_acting_policy  # noqa: E402
from kuka_rl.training.workers import ordered_map  # noqa: E402

BLOCK = 25  # episodes per worker task


def refined_policy(agent, samples: int, sigma: float, seed: int) -> Callable[[np.ndarray], np.ndarray]:
    """The actor's action or the perturbation of it that the twin critic scores highest."""
    generator = torch.Generator().manual_seed(seed)

    @torch.no_grad()
    def act(obs: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(np.asarray(obs, dtype=np.float32)).reshape(1, -1)
        greedy = agent.actor(x)
        noise = sigma * torch.randn((samples, greedy.shape[1]), generator=generator)
        candidates = torch.cat([greedy, (greedy + noise).clamp(-1.0, 1.0)])
        q1, q2 = agent.critic(x.expand(len(candidates), -1), candidates)
        return candidates[int(torch.argmax(torch.minimum(q1, q2).reshape(-1)))].numpy()

    return act


def _load(checkpoint: str):
    if is_policy_file(checkpoint):
        raise ValueError(f"{checkpoint}: an exported policy has no critic; give a training checkpoint")
    config, agent, trained = load_acting_policy(checkpoint)
    if agent.name != "td3" or config.learner.her:
        raise ValueError(f"{checkpoint}: the refinement needs a TD3 checkpoint without HER, got {agent.name}")
    return config, agent, trained


def _block(checkpoint: str, split: str, seed: int, first: int, count: int, samples: int, sigma: float) -> EvalResult:
    """Evaluation episodes ``first`` .. ``first + count - 1`` (a top-level function: a worker process runs it)."""
    config, agent, trained = _load(checkpoint)
    act = refined_policy(agent, samples, sigma, seed=first)
    return evaluate_policy(config, act, split, count, seed, reset=agent.reset, trained_episodes=trained,
                           first_episode=first)


def score(checkpoint: str, split: str, episodes: int, seed: int, samples: int, sigma: float,
          workers: int = 1) -> EvalResult:
    """The refined policy on `kuka_rl evaluate`'s scenes, in blocks of ``BLOCK`` episodes over ``workers``."""
    tasks = [(checkpoint, split, seed, first, min(BLOCK, episodes - first), samples, sigma)
             for first in range(0, episodes, BLOCK)]
    return EvalResult.combine(list(ordered_map(_block, tasks, workers, "critic refinement")))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", help="a TD3 training checkpoint (a run directory or its checkpoint/)")
    parser.add_argument("--split", default="test", choices=OBJECT_SETS)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0, help="evaluation seed, as `kuka_rl evaluate --seed`")
    parser.add_argument("--samples", type=int, default=32, help="perturbations scored by the critic per step")
    parser.add_argument("--sigma", type=float, default=0.03, help="their standard deviation (action units)")
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.samples < 1 or not args.sigma > 0 or args.workers < 1:
        parser.error("--episodes, --samples and --workers must be >= 1 and --sigma > 0")
    torch.set_num_threads(1)
    try:
        _load(args.checkpoint)
    except (ValueError, OSError, CheckpointError) as error:
        parser.error(str(error))
    print(f"{args.checkpoint}: {args.episodes} exact-physics evaluation episodes on the {args.split!r} objects, "
          f"seed {args.seed}")
    plays = (("actor", lambda: evaluate(args.checkpoint, args.split, args.episodes, args.seed, workers=args.workers)),
             (f"critic's pick of {args.samples} + 1 (sigma {args.sigma:g})",
              lambda: score(args.checkpoint, args.split, args.episodes, args.seed, args.samples, args.sigma,
                            args.workers)))
    for name, play in plays:
        start = time.monotonic()
        result = play()
        low, high = result.interval
        print(f"{name}: {result.successes}/{result.episodes} = {result.success_rate:.3f} [{low:.3f}, {high:.3f}] "
              f"({time.monotonic() - start:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
