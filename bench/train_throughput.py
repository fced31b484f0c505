"""Episodes per second with learning on: kuka_rl's in-process trainer vs Stable-Baselines3's DDPG.

Both train DDPG ([400, 300], Gaussian noise sigma 1, batch 256, one gradient step per env step after
the same number of warm-up steps) on the same `KukaGraspEnv` (default objects, height hack), on the
same torch thread count, one after the other in one process, repeated in alternating rounds.

  python bench/train_throughput.py [--episodes 40] [--warmup 100] [--rounds 2] [--threads 1]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parent.parent


def run_ours(episodes: int, warmup: int, batch_size: int, seed: int) -> float:
    from kuka_rl.config import load_config
    from kuka_rl.training.trainer import Trainer

    overrides = {
        "learner_node.episodes": episodes, "learner_node.warmup_steps": warmup,
        "learner_node.batch_size": batch_size, "learner_node.updates_per_step": 1.0,
        "learner_node.replay": "uniform", "learner_node.tensorboard": False,
        "learner_node.checkpoint_every": 10 * episodes, "learner_node.seed": seed,
    }
    config = load_config(REPO / "config" / "ddpg.yaml", overrides)
    with tempfile.TemporaryDirectory() as out:
        trainer = Trainer(config, out, progress=False)
        start = time.perf_counter()
        trainer.train(episodes)
        elapsed = time.perf_counter() - start
        trainer.close()
    return episodes / elapsed


def run_sb3(episodes: int, warmup: int, batch_size: int, seed: int) -> float:
    from stable_baselines3 import DDPG
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.noise import NormalActionNoise

    from kuka_rl.envs import KukaGraspEnv

    class StopAfterEpisodes(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.episodes = 0

        def _on_step(self) -> bool:
            self.episodes += int(np.sum(self.locals["dones"]))
            return self.episodes < episodes

    env = KukaGraspEnv()
    model = DDPG(
        "MlpPolicy", env, buffer_size=100_000, batch_size=batch_size, learning_starts=warmup, train_freq=1,
        gradient_steps=1, action_noise=NormalActionNoise(np.zeros(3), np.ones(3)),
        policy_kwargs={"net_arch": [400, 300]}, device="cpu", seed=seed, verbose=0,
    )
    callback = StopAfterEpisodes()
    start = time.perf_counter()
    model.learn(total_timesteps=episodes * 8 + warmup, callback=callback)
    elapsed = time.perf_counter() - start
    env.close()
    return callback.episodes / elapsed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=40)
    parser.add_argument("--warmup", type=int, default=100, help="env steps before learning starts")
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--batch-size", type=int, default=256)
    parser.add_argument("--json", help="write the results here as JSON")
    args = parser.parse_args(argv)
    if min(args.episodes, args.rounds, args.threads, args.batch_size) < 1 or args.warmup < 0:
        parser.error("--episodes, --rounds, --threads, --batch-size must be >= 1 and --warmup >= 0")
    torch.set_num_threads(args.threads)
    rates: dict[str, list[float]] = {"kuka_rl": [], "sb3": []}
    for r in range(args.rounds):
        rates["kuka_rl"].append(run_ours(args.episodes, args.warmup, args.batch_size, seed=r))
        rates["sb3"].append(run_sb3(args.episodes, args.warmup, args.batch_size, seed=r))
        print(f"round {r + 1}/{args.rounds}: kuka_rl {rates['kuka_rl'][-1]:.2f} eps/s, "
              f"sb3 {rates['sb3'][-1]:.2f} eps/s", flush=True)
    ratios = [a / b for a, b in zip(rates["kuka_rl"], rates["sb3"], strict=True)]
    summary = {
        "machine": f"{platform.machine()}, {os.cpu_count()} cpus", "threads": args.threads,
        "episodes": args.episodes, "warmup": args.warmup, "batch_size": args.batch_size,
        "kuka_rl_median": statistics.median(rates["kuka_rl"]), "sb3_median": statistics.median(rates["sb3"]),
        "ratio_median": statistics.median(ratios),
    }
    print(f"\nDDPG training on KukaGraspEnv, 1 update/step, batch {args.batch_size}: "
          f"kuka_rl {summary['kuka_rl_median']:.2f} eps/s, SB3 {summary['sb3_median']:.2f} eps/s, "
          f"ratio {summary['ratio_median']:.2f}x (median of {args.rounds} rounds)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(summary, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
