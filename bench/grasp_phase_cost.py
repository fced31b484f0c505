"""Where an episode's time goes: microseconds per simulation step in each phase of KukaGraspEnv.

  python bench/grasp_phase_cost.py [--episodes 10]

Runs the scripted policy with the futile-grasp skips off, so every phase runs in full, and times
the action steps, the 500 closing steps and the 500 lifting steps separately. It shows why the
physics floor, not rendering or resets, bounds the speed-up over the stock env: steps with finger
contacts on the tray cost several times an idle step.
"""

from __future__ import annotations

import argparse
import statistics
import time

import pybullet as p

from kuka_rl.envs import KukaGraspEnv
from kuka_rl.envs import kuka_grasp_env as env_module
from kuka_rl.envs.scripted import scripted_action


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=10)
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error("--episodes must be >= 1")
    env = KukaGraspEnv(objects="train", skip_futile_grasp=False)
    phase = {"name": "action"}
    costs: dict[str, list[float]] = {"reset": [], "settle": [], "action": [], "close": [], "lift": []}
    real_step = p.stepSimulation

    def timed_step(*a, **k):
        start = time.perf_counter()
        real_step(*a, **k)
        costs[phase["name"]].append(time.perf_counter() - start)

    env_module.p.stepSimulation = timed_step
    real_apply = env.arm.apply_action

    def tracking_apply(dx, dy, dz, da, finger):
        if finger < env_module.FINGER_OPEN or (dx == dy == da == 0 and dz == 0):
            phase["name"] = "close"
        if dz == 0.001:
            phase["name"] = "lift"
        real_apply(dx, dy, dz, da, finger)

    env.arm.apply_action = tracking_apply
    try:
        for seed in range(args.episodes):
            phase["name"] = "settle"
            start = time.perf_counter()
            obs, _ = env.reset(seed=seed)
            costs["reset"].append(time.perf_counter() - start)
            done = False
            while not done:
                phase["name"] = "action"
                obs, _, terminated, truncated, _ = env.step(scripted_action(obs))
                done = terminated or truncated
    finally:
        env_module.p.stepSimulation = real_step
    print(f"{'phase':<8} {'steps/episode':>14} {'median us/step':>15} {'ms/episode':>11}")
    for name in ("settle", "action", "close", "lift"):
        samples = costs[name]
        per_episode = sum(samples) / args.episodes * 1e3
        print(f"{name:<8} {len(samples) / args.episodes:>14.0f} {statistics.median(samples) * 1e6:>15.0f} "
              f"{per_episode:>11.1f}")
    print(f"{'reset':<8} {'(all of it)':>14} {'':>15} {statistics.median(costs['reset']) * 1e3:>11.1f}")
    env.close()
    stock_overheads(args.episodes)
    return 0


def stock_overheads(episodes: int) -> None:
    """What the stock env does besides our physics: the world rebuild in reset, and the camera."""
    import os
    import sys

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from stock_env import make_stock_env, seed_stock_env

    stock = make_stock_env()
    resets, cameras = [], []
    for seed in range(episodes):
        seed_stock_env(seed)
        start = time.perf_counter()
        stock.reset()
        resets.append(time.perf_counter() - start)
        start = time.perf_counter()
        stock._get_observation()
        cameras.append(time.perf_counter() - start)
    print(f"stock env: reset (rebuild + settle) median {statistics.median(resets) * 1e3:.1f} ms, "
          f"one 48x48 camera image median {statistics.median(cameras) * 1e3:.1f} ms (8 per episode at most)")


if __name__ == "__main__":
    raise SystemExit(main())
