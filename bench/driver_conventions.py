"""The simulator's arm conventions a real driver must match (docs/real-robot.md, kuka_rl/ros/driver_rules.py).

    .venv/bin/python bench/driver_conventions.py [--episodes 300] [--seed 0]

Measures, in KukaGraspEnv with random actions: the start pose after a reset (flange position,
gripper quaternion, its yaw), how far the gripper tilts from pointing down during episodes (the
tolerance of rule R10), and which way a positive yaw action turns the gripper yaw (rule R17), with
and without the height hack.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from kuka_rl.envs import KukaGraspEnv
from kuka_rl.ros.driver_rules import tilt_deg
from kuka_rl.task import DA, wrap_angle, yaw_from_quaternion
from kuka_rl.training.common import episode_seed


def measure(height_hack: bool, episodes: int, seed: int) -> dict[str, object]:
    env = KukaGraspEnv(height_hack=height_hack)
    rng = np.random.default_rng(seed)
    starts, tilts, ratios = [], [], []
    try:
        for episode in range(episodes):
            env.reset(seed=episode_seed(seed, episode))
            starts.append(env.observed_poses)
            done = False
            while not done:
                yaw_before = yaw_from_quaternion(env.observed_poses[1])
                action = rng.uniform(-1.0, 1.0, 3 if height_hack else 4).astype(np.float32)
                _, _, terminated, truncated, _ = env.step(action)
                orientation = env.observed_poses[1]
                tilts.append(tilt_deg(orientation))
                if abs(action[-1]) >= 0.4:  # rule R17 judges turns of at least 0.1 rad
                    ratios.append(wrap_angle(yaw_from_quaternion(orientation) - yaw_before) / (action[-1] * DA))
                done = terminated or truncated
    finally:
        env.close()
    positions = np.array([s[0] for s in starts])
    quaternions = np.array([s[1] for s in starts])
    ratio = np.array(ratios)
    return {"start position (m)": positions.mean(0).round(4).tolist(),
            "start position spread (m)": float(np.ptp(positions, axis=0).max()),
            "start quaternion (x, y, z, w)": quaternions.mean(0).round(4).tolist(),
            "start yaw (rad)": round(yaw_from_quaternion(quaternions[0]), 5),
            "steps": len(tilts),
            "tilt from pointing down, max (deg)": round(max(tilts), 2),
            "tilt p99 (deg)": round(float(np.percentile(tilts, 99)), 2),
            "yaw turned / (yaw action x DA), mean": round(float(ratio.mean()), 3),
            "same-sign turns (ratio > 0), max ratio": round(float(ratio.max()), 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    for height_hack in (True, False):
        print(f"height_hack={height_hack}, {args.episodes} episodes of random actions:")
        for key, value in measure(height_hack, args.episodes, args.seed).items():
            print(f"  {key}: {value}")
    print(f"(pi = {math.pi:.5f})")


if __name__ == "__main__":
    main()
