"""How long must the scripted lift be? The lift step at which each successful grasp's object passes 0.2 m.

  python bench/lift_crossing.py [--scenes 100] [--physics exact]

Runs the scripted policy with the futile-grasp skips off, records the object's height after every
lift step, and prints, over the successful episodes, when the object first rose above the success
height and how many successes a lift of N steps would have kept (the object above 0.2 m after N
steps). It is why the "fast" profile keeps the stock 500-step lift (docs/environment.md).
"""

from __future__ import annotations

import argparse

import numpy as np
import pybullet as p

from kuka_rl.envs import KukaGraspEnv
from kuka_rl.envs.physics import PHYSICS_NAMES
from kuka_rl.envs.scripted import scripted_action
from kuka_rl.task import LIFT_SUCCESS_HEIGHT

LIFT_LENGTHS = (250, 350, 400, 450, 475, 500)


def lift_heights(env: KukaGraspEnv, drops: list) -> tuple[bool, list[float]]:
    """(success, object height after each lift step) of one scripted episode."""
    heights: list[float] = []
    real_apply = env.arm.apply_action

    def recording_apply(dx, dy, dz, da, finger):
        if dz == 0.001:  # the lift's command; record the height the previous lift step reached
            heights.append(p.getBasePositionAndOrientation(env._object_uids[0], physicsClientId=env._client)[0][2])
        real_apply(dx, dy, dz, da, finger)

    env.arm.apply_action = recording_apply
    try:
        obs, _ = env.reset(options={"drops": drops})
        done, info = False, {}
        while not done:
            obs, _, terminated, truncated, info = env.step(scripted_action(obs))
            done = terminated or truncated
    finally:
        env.arm.apply_action = real_apply
    if heights:  # each entry is the height before a lift step: shift by one, add the last step's result
        final = p.getBasePositionAndOrientation(env._object_uids[0], physicsClientId=env._client)[0][2]
        heights = heights[1:] + [final]
    return bool(info["grasp_success"]), heights


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=100)
    parser.add_argument("--physics", default="exact", choices=PHYSICS_NAMES)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.scenes < 1:
        parser.error("--scenes must be >= 1")
    env = KukaGraspEnv(objects="default", physics=args.physics, skip_futile_grasp=False)
    crossings, kept = [], {n: 0 for n in LIFT_LENGTHS if n <= env.physics.grasp_lift_steps}
    for scene in range(args.scenes):
        success, heights = lift_heights(env, env.sample_drops(np.random.default_rng([args.seed, scene])))
        if not success:
            continue
        above = np.asarray(heights) > LIFT_SUCCESS_HEIGHT
        crossings.append(int(np.argmax(above)) + 1)
        for n in kept:
            kept[n] += bool(above[n - 1])
    env.close()
    print(f"{args.physics} physics, scripted policy, {args.scenes} scenes: {len(crossings)} successes")
    if crossings:
        print(f"lift step at which the object first passes {LIFT_SUCCESS_HEIGHT} m: min {min(crossings)}, "
              f"median {int(np.median(crossings))}, max {max(crossings)}")
        print("successes a shorter lift keeps: "
              + ", ".join(f"{n} steps {k}/{len(crossings)}" for n, k in kept.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
