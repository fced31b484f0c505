"""Gradient updates per second: kuka_rl's DDPG learner step vs Stable-Baselines3's DDPG.train.

Same networks ([400, 300] actor and critic), batch 256, observation 8 / action 3 (KukaGraspEnv's
defaults), replay of 100k random transitions, same torch thread count, alternating rounds in one
process. Ours is the whole learner step the trainer runs: PER sample (report scheme), update,
priority refresh; SB3's is its uniform-replay `train()`, so ours carries the extra PER work.

  python bench/learner_throughput.py [--updates 200] [--rounds 5] [--threads 1]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import numpy as np
import torch

OBS_DIM, ACT_DIM, BUFFER = 8, 3, 100_000


def ours(batch_size: int):
    from kuka_rl.agents import Batch, make_agent
    from kuka_rl.replay import PrioritizedReplayBuffer

    rng = np.random.default_rng(0)
    agent = make_agent("ddpg", OBS_DIM, ACT_DIM, seed=0, hidden_sizes=[400, 300])
    buffer = PrioritizedReplayBuffer(BUFFER, OBS_DIM, (ACT_DIM,), np.float32, seed=0, scheme="report")
    buffer.add_batch({
        "obs": rng.normal(size=(BUFFER, OBS_DIM)).astype(np.float32),
        "action": rng.uniform(-1, 1, (BUFFER, ACT_DIM)).astype(np.float32),
        "reward": (rng.random(BUFFER) < 0.1).astype(np.float32),
        "next_obs": rng.normal(size=(BUFFER, OBS_DIM)).astype(np.float32),
        "done": (rng.random(BUFFER) < 0.14).astype(np.float32),
    })

    def run(n: int) -> None:
        for _ in range(n):
            b = buffer.sample(batch_size)
            info = agent.update(Batch(b.obs, b.action, b.reward, b.next_obs, b.done, None))
            buffer.update_priorities(b.indices, info["td_errors"])

    return run


def sb3(batch_size: int):
    import gymnasium as gym
    from stable_baselines3 import DDPG

    class Dummy(gym.Env):
        observation_space = gym.spaces.Box(-5, 5, (OBS_DIM,), np.float32)
        action_space = gym.spaces.Box(-1, 1, (ACT_DIM,), np.float32)

        def reset(self, *, seed=None, options=None):
            return np.zeros(OBS_DIM, np.float32), {}

        def step(self, action):
            return np.zeros(OBS_DIM, np.float32), 0.0, True, False, {}

    model = DDPG("MlpPolicy", Dummy(), buffer_size=BUFFER, batch_size=batch_size, learning_starts=0,
                 policy_kwargs={"net_arch": [400, 300]}, device="cpu", seed=0, verbose=0)
    rng = np.random.default_rng(0)
    for _ in range(BUFFER // 1000):
        for _ in range(1000):
            model.replay_buffer.add(
                rng.normal(size=(1, OBS_DIM)).astype(np.float32), rng.normal(size=(1, OBS_DIM)).astype(np.float32),
                rng.uniform(-1, 1, (1, ACT_DIM)).astype(np.float32), np.array([float(rng.random() < 0.1)]),
                np.array([rng.random() < 0.14]), [{}],
            )
    model._setup_learn(1, callback=None)

    def run(n: int) -> None:
        model.train(gradient_steps=n, batch_size=batch_size)

    return run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=200, help="updates per round")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1, help="torch threads for both")
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--json", help="write the results here as JSON")
    args = parser.parse_args(argv)
    if min(args.updates, args.rounds, args.threads, args.batch_size) < 1:
        parser.error("--updates, --rounds, --threads and --batch-size must be >= 1")
    torch.set_num_threads(args.threads)
    runners = {"kuka_rl": ours(args.batch_size), "sb3": sb3(args.batch_size)}
    for run in runners.values():
        run(10)  # warm up allocators
    rates: dict[str, list[float]] = {name: [] for name in runners}
    for r in range(args.rounds):
        for name, run in runners.items():
            start = time.perf_counter()
            run(args.updates)
            rates[name].append(args.updates / (time.perf_counter() - start))
        print(f"round {r + 1}/{args.rounds}: " + ", ".join(f"{n} {v[-1]:.1f} updates/s" for n, v in rates.items()),
              flush=True)
    ratios = [a / b for a, b in zip(rates["kuka_rl"], rates["sb3"], strict=True)]
    summary = {
        "machine": f"{platform.machine()}, {os.cpu_count()} cpus", "threads": args.threads,
        "batch_size": args.batch_size, "kuka_rl_median": statistics.median(rates["kuka_rl"]),
        "sb3_median": statistics.median(rates["sb3"]), "ratio_median": statistics.median(ratios),
    }
    print(f"\nDDPG [400, 300], batch {args.batch_size}, {args.threads} thread(s): "
          f"kuka_rl {summary['kuka_rl_median']:.1f} updates/s (with PER), SB3 {summary['sb3_median']:.1f} updates/s, "
          f"ratio {summary['ratio_median']:.2f}x (median of {args.rounds} rounds)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(summary, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
