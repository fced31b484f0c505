"""Episodes per second and scripted-policy success: stock `KukaDiverseObjectEnv` vs `KukaGraspEnv`.

Three envs run the same task (one object from the 900-object train split, continuous actions, height
hack on) side by side in one process, taking turns in rounds so machine noise hits all alike, and on
the same scenes: episode k of each env drops the same object at the same pose and gets the same
actions. The stock env and `KukaGraspEnv(physics="exact")` do the same physics (bitwise equal,
tests/envs/test_stock_equivalence.py), so their difference in speed is overhead removed;
`KukaGraspEnv(physics="fast")` is the training profile (kuka_rl/envs/physics.py), statistically
equal only (bench/physics_fidelity.py), and its ratio to the stock env is the training speed-up.

  python bench/env_throughput.py                      # defaults used for docs/environment.md
  python bench/env_throughput.py --episodes 10 --rounds 3 --scripted-episodes 50

Speed is measured under a uniform random policy (what an agent does early in training) and,
separately, under the scripted policy; success is compared under the scripted policy with a
two-proportion z-test.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from stock_env import make_stock_env, reset_stock_to_scene, stock_features  # noqa: E402

from kuka_rl.envs import KukaGraspEnv  # noqa: E402
from kuka_rl.envs.physics import agreement, two_proportion_z, wilson_interval  # noqa: E402
from kuka_rl.envs.scripted import scripted_action  # noqa: E402

OURS = ("exact", "fast")  # KukaGraspEnv physics profiles, measured beside the stock env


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


def speed_rounds(stock, ours: dict[str, KukaGraspEnv], policy: str, episodes: int, rounds: int,
                 first_seed: int) -> dict:
    """Rounds of the same scenes in every env, the order rotated each round; medians of rates and ratios."""
    runners = {"stock": lambda scenes, seeds: run_stock(stock, scenes, seeds, policy)}
    for name, env in ours.items():
        runners[name] = lambda scenes, seeds, env=env: run_ours(env, scenes, seeds, policy)
    names = list(runners)
    rates: dict[str, list[float]] = {name: [] for name in names}
    rewards: dict[str, list[float]] = {name: [] for name in names}
    for r in range(rounds):
        seeds = list(range(first_seed + r * episodes, first_seed + (r + 1) * episodes))
        scenes = [scene(ours["exact"], s) for s in seeds]
        for name in names[r % len(names):] + names[:r % len(names)]:
            rate, round_rewards = runners[name](scenes, seeds)
            rates[name].append(rate)
            rewards[name] += round_rewards
        print(f"  [{policy}] round {r + 1}/{rounds}: " + ", ".join(
            f"{label(name)} {rates[name][-1]:.2f} eps/s" for name in names), flush=True)
    result = {"policy": policy, "episodes_per_round": episodes, "rounds": rounds,
              "stock_eps_per_s_median": statistics.median(rates["stock"]),
              "stock_success": sum(rewards["stock"]) / len(rewards["stock"]), "stock_rewards": rewards["stock"]}
    for name in ours:
        prefix = "kuka_rl" if name == "exact" else f"kuka_rl_{name}"
        ratios = [o / s for o, s in zip(rates[name], rates["stock"], strict=True)]
        result[f"{prefix}_eps_per_s_median"] = statistics.median(rates[name])
        result["ratio_median" if name == "exact" else f"{name}_ratio_median"] = statistics.median(ratios)
        result[f"{prefix}_success"] = sum(rewards[name]) / len(rewards[name])
        result[f"{prefix}_rewards"] = rewards[name]
    result["fast_over_exact_ratio_median"] = statistics.median(
        [f / e for f, e in zip(rates["fast"], rates["exact"], strict=True)])
    return result


def label(name: str) -> str:
    return "stock" if name == "stock" else f"kuka_rl {name}"


def success_z(stock_rewards: list[float], our_rewards: list[float]) -> float:
    """Two-proportion z of ours - stock."""
    return two_proportion_z(int(sum(stock_rewards)), len(stock_rewards), int(sum(our_rewards)), len(our_rewards))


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
    ours = {name: KukaGraspEnv(objects="train", num_objects=1, physics=name) for name in OURS}
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, "
          f"python {platform.python_version()}", flush=True)
    random_speed = speed_rounds(stock, ours, "random", args.episodes, args.rounds, first_seed=0)
    scripted = speed_rounds(stock, ours, "scripted", args.scripted_episodes, 1, first_seed=10_000)
    z = success_z(scripted["stock_rewards"], scripted["kuka_rl_rewards"])
    z_fast = success_z(scripted["stock_rewards"], scripted["kuka_rl_fast_rewards"])
    agree = sum(a == b for a, b in zip(scripted["stock_rewards"], scripted["kuka_rl_rewards"], strict=True))
    agree += sum(a == b for a, b in zip(random_speed["stock_rewards"], random_speed["kuka_rl_rewards"], strict=True))
    total = len(scripted["stock_rewards"]) + len(random_speed["stock_rewards"])
    fast_agreement = agreement(scripted["stock_rewards"] + random_speed["stock_rewards"],
                               scripted["kuka_rl_fast_rewards"] + random_speed["kuka_rl_fast_rewards"])
    n = args.scripted_episodes
    summary = {
        "random_policy": {k: v for k, v in random_speed.items() if not k.endswith("_rewards")},
        "scripted_policy": {k: v for k, v in scripted.items() if not k.endswith("_rewards")},
        "scripted_success_z": z, "scripted_success_z_fast": z_fast,
        "speed_stats": {name: env.stats for name, env in ours.items()},
        "episodes_with_equal_reward": [agree, total], "fast_share_of_episodes_with_equal_reward": fast_agreement,
    }
    rounds = f"median of {args.rounds} rounds"
    print()
    for title, result in (("random policy:  ", random_speed), ("scripted policy:", scripted)):
        print(f"{title} stock {result['stock_eps_per_s_median']:.2f} eps/s, "
              f"kuka_rl exact {result['kuka_rl_eps_per_s_median']:.2f} eps/s ({result['ratio_median']:.2f}x), "
              f"kuka_rl fast {result['kuka_rl_fast_eps_per_s_median']:.2f} eps/s "
              f"({result['fast_ratio_median']:.2f}x stock, {result['fast_over_exact_ratio_median']:.2f}x exact)"
              + (f" ({rounds})" if result is random_speed else ""))
    for name, rewards_key, z_value in (("exact", "kuka_rl_rewards", z), ("fast", "kuka_rl_fast_rewards", z_fast)):
        lo, hi = wilson_interval(int(sum(scripted[rewards_key])), n)
        s_lo, s_hi = wilson_interval(int(sum(scripted["stock_rewards"])), n)
        print(f"scripted success: stock {scripted['stock_success']:.3f} [{s_lo:.3f}, {s_hi:.3f}], kuka_rl {name} "
              f"{sum(scripted[rewards_key]) / n:.3f} [{lo:.3f}, {hi:.3f}] (n={n} each), z = {z_value:+.2f} -> "
              f"{'equal within sampling error' if abs(z_value) < 1.96 else 'DIFFERENT'} at 95 %")
    print(f"same scene, same actions: equal reward in {agree} of {total} episodes (exact); "
          f"fast: same outcome as stock in {fast_agreement:.3f} of them")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(summary, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
