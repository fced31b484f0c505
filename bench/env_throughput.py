"""Episodes per second and scripted-policy success: stock `KukaDiverseObjectEnv` vs `KukaGraspEnv`.

Both envs run the same task (one object from the 900-object train split, continuous actions, height
hack on) side by side in one process, alternating in rounds so machine noise hits both alike, and on
the same scenes: episode k of each env drops the same object at the same pose and gets the same
actions, so the physics is the same work in both (KukaGraspEnv is bitwise equal to the stock env,
tests/envs/test_stock_equivalence.py) and any difference in speed is overhead removed.

  python bench/env_throughput.py                      # defaults used for docs/environment.md
  python bench/env_throughput.py --episodes 10 --rounds 3 --scripted-episodes 50

Speed is measured under a uniform random policy (what an agent does early in training) and,
separately, under the scripted policy; success is compared under the scripted policy with a
two-proportion z-test.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from stock_env import make_stock_env, reset_stock_to_scene, stock_features  # noqa: E402

from kuka_rl.envs import KukaGraspEnv  # noqa: E402
from kuka_rl.envs.scripted import scripted_action  # noqa: E402
from kuka_rl.training.common import wilson_interval  # noqa: E402


def scene(env: KukaGraspEnv, seed: int) -> list:
    return env.sample_drops(np.random.default_rng(seed))


def run_stock(env, scenes, seeds, policy: str) -> tuple[float, list[float]]:
    rewards = []
    start = time.perf_counter()
    for drops, seed in zip(scenes, seeds, strict=True):
        rng = np.random.default_rng(seed + 1_000_000)
        reset_stock_to_scene(env, drops)
        done, reward = False, 0.0
        while not done:
            if policy == "random":
                action = rng.uniform(-1, 1, 3).astype(np.float32)
            else:
                action = scripted_action(stock_features(env))
            _, reward, done, _ = env.step(action)
        rewards.append(float(reward))
    return len(seeds) / (time.perf_counter() - start), rewards


def run_ours(env, scenes, seeds, policy: str) -> tuple[float, list[float]]:
    rewards = []
    start = time.perf_counter()
    for drops, seed in zip(scenes, seeds, strict=True):
        rng = np.random.default_rng(seed + 1_000_000)
        obs, _ = env.reset(options={"drops": drops})
        done, reward = False, 0.0
        while not done:
            action = rng.uniform(-1, 1, 3).astype(np.float32) if policy == "random" else scripted_action(obs)
            obs, reward, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
        rewards.append(float(reward))
    return len(seeds) / (time.perf_counter() - start), rewards


def two_proportion_z(a: list[float], b: list[float]) -> float:
    na, nb = len(a), len(b)
    pa, pb = sum(a) / na, sum(b) / nb
    pooled = (sum(a) + sum(b)) / (na + nb)
    se = math.sqrt(max(pooled * (1 - pooled) * (1 / na + 1 / nb), 1e-12))
    return (pa - pb) / se


def speed_rounds(stock, ours, policy: str, episodes: int, rounds: int, first_seed: int) -> dict:
    stock_rates, our_rates = [], []
    stock_rewards, our_rewards = [], []
    for r in range(rounds):
        seeds = list(range(first_seed + r * episodes, first_seed + (r + 1) * episodes))
        scenes = [scene(ours, s) for s in seeds]
        rate, rewards = run_stock(stock, scenes, seeds, policy)
        stock_rates.append(rate)
        stock_rewards += rewards
        rate, rewards = run_ours(ours, scenes, seeds, policy)
        our_rates.append(rate)
        our_rewards += rewards
        print(f"  [{policy}] round {r + 1}/{rounds}: stock {stock_rates[-1]:.2f} eps/s, "
              f"kuka_rl {our_rates[-1]:.2f} eps/s", flush=True)
    ratios = [o / s for o, s in zip(our_rates, stock_rates, strict=True)]
    return {
        "policy": policy, "episodes_per_round": episodes, "rounds": rounds,
        "stock_eps_per_s_median": statistics.median(stock_rates),
        "kuka_rl_eps_per_s_median": statistics.median(our_rates),
        "ratio_median": statistics.median(ratios),
        "stock_success": sum(stock_rewards) / len(stock_rewards),
        "kuka_rl_success": sum(our_rewards) / len(our_rewards),
        "stock_rewards": stock_rewards, "kuka_rl_rewards": our_rewards,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20, help="episodes per env per speed round")
    parser.add_argument("--rounds", type=int, default=3, help="alternating speed rounds")
    parser.add_argument("--scripted-episodes", type=int, default=200, help="episodes per env for success")
    parser.add_argument("--json", help="write the results here as JSON")
    args = parser.parse_args(argv)
    if min(args.episodes, args.rounds, args.scripted_episodes) < 1:
        parser.error("--episodes, --rounds and --scripted-episodes must be >= 1")

    stock = make_stock_env()
    ours = KukaGraspEnv(objects="train", num_objects=1)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
          f"python {platform.python_version()}", flush=True)
    random_speed = speed_rounds(stock, ours, "random", args.episodes, args.rounds, first_seed=0)
    scripted = speed_rounds(stock, ours, "scripted", args.scripted_episodes, 1, first_seed=10_000)
    z = two_proportion_z(scripted["stock_rewards"], scripted["kuka_rl_rewards"])
    agree = sum(a == b for a, b in zip(scripted["stock_rewards"], scripted["kuka_rl_rewards"], strict=True))
    agree += sum(a == b for a, b in zip(random_speed["stock_rewards"], random_speed["kuka_rl_rewards"], strict=True))
    total = len(scripted["stock_rewards"]) + len(random_speed["stock_rewards"])
    n = args.scripted_episodes
    s_lo, s_hi = wilson_interval(int(sum(scripted["stock_rewards"])), n)
    o_lo, o_hi = wilson_interval(int(sum(scripted["kuka_rl_rewards"])), n)
    summary = {
        "random_policy": {k: v for k, v in random_speed.items() if not k.endswith("_rewards")},
        "scripted_policy": {k: v for k, v in scripted.items() if not k.endswith("_rewards")},
        "scripted_success_z": z, "speed_stats": ours.stats, "episodes_with_equal_reward": [agree, total],
    }
    print()
    print(f"random policy:   stock {random_speed['stock_eps_per_s_median']:.2f} eps/s, "
          f"kuka_rl {random_speed['kuka_rl_eps_per_s_median']:.2f} eps/s, "
          f"ratio {random_speed['ratio_median']:.2f}x (median of {args.rounds} rounds)")
    print(f"scripted policy: stock {scripted['stock_eps_per_s_median']:.2f} eps/s, "
          f"kuka_rl {scripted['kuka_rl_eps_per_s_median']:.2f} eps/s, ratio {scripted['ratio_median']:.2f}x")
    print(f"scripted success: stock {scripted['stock_success']:.3f} [{s_lo:.3f}, {s_hi:.3f}], "
          f"kuka_rl {scripted['kuka_rl_success']:.3f} [{o_lo:.3f}, {o_hi:.3f}] (n={n} each), "
          f"z = {z:+.2f} -> {'equal within sampling error' if abs(z) < 1.96 else 'DIFFERENT'} at 95 %")
    print(f"same scene, same actions: equal reward in {agree} of {total} episodes")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(summary, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
