"""How much a second process adds on this machine: the ceiling for any 2-process layout (the ROS graph).

Runs the same work once alone and then as 2 processes in parallel, and prints the total throughput
of the pair relative to one process alone (2.0 = two full cores):

- a pure-Python loop (CPU only);
- KukaGraspEnv episodes under a uniform random policy (PyBullet).

  python bench/core_scaling.py [--seconds 10]
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import platform
import time


def python_loop(seconds: float) -> float:
    """Iterations per second of a plain Python loop."""
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for _ in range(10_000):
            n += 1
    return n / (time.perf_counter() - start)


def env_loop(seconds: float) -> float:
    """Episodes per second of KukaGraspEnv under a random policy."""
    import numpy as np

    from kuka_rl.envs import KukaGraspEnv

    env = KukaGraspEnv()
    rng = np.random.default_rng(os.getpid())
    episodes, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        env.reset(seed=int(rng.integers(1 << 30)))
        done = False
        while not done:
            _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 3).astype(np.float32))
            done = terminated or truncated
        episodes += 1
    rate = episodes / (time.perf_counter() - start)
    env.close()
    return rate


def scaling(work, seconds: float) -> tuple[float, float]:
    alone = work(seconds)
    with mp.get_context("spawn").Pool(2) as pool:
        pair = pool.map(work, [seconds, seconds])
    return alone, sum(pair) / alone


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="length of each measurement")
    args = parser.parse_args(argv)
    if args.seconds <= 0:
        parser.error("--seconds must be > 0")
    print(f"machine: {platform.machine()}, {os.cpu_count()} cpus, load {os.getloadavg()[0]:.1f}")
    for name, work, unit in (("python loop", python_loop, "it/s"), ("KukaGraspEnv", env_loop, "episodes/s")):
        alone, ratio = scaling(work, args.seconds)
        print(f"{name}: one process {alone:,.2f} {unit}; two in parallel give {ratio:.2f}x one process in total")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
