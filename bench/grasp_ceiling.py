"""How far a policy is from what the scripted grasp allows: a pose search on the scenes the policy misses.

    python bench/grasp_ceiling.py [--checkpoint kuka_rl/assets/shipped_policy.json] [--split default]
                                  [--episodes 200] [--seed 0] [--yaws 8] [--offset-m 0.012] [--workers 1]
                                  [--object ID]

Each episode ends in the env's scripted close-and-lift at the gripper's last pose, so what any policy can grasp
is bounded by the poses it can reach. The policy plays the evaluation scenes (`kuka_rl evaluate`'s: same split,
seed and exact physics); on each scene it misses, a search replays the scene with the footprint controller
(kuka_rl.envs.scripted) aimed at the footprint's centre plus an xy offset (3 x 3 grid, +-``--offset-m``) and
turned ``--yaws`` evenly spaced extra angles over the half turn (the gripper is symmetric under a half turn):
9 x ``yaws`` grasps per missed scene. It prints the policy's success, the scenes the search rescues, and the
success a policy would have that grasped every scene the policy or the search grasps (an estimate of the
ceiling from these poses, not a bound: a policy may reach poses off the grid), each with its Wilson interval.

``--object ID`` asks how hard one object is instead: the policy is not played, and every scene of the evaluation
whose object is ID is searched, grasped or not, with the share of the grid's poses that grasp it.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kuka_rl.envs.objects import resolve_object_ids  # noqa: E402
from kuka_rl.envs.physics import wilson_interval  # noqa: E402
from kuka_rl.envs.scripted import scripted_action  # noqa: E402
from kuka_rl.training.common import episode_seed, make_env, sim_feature_names  # noqa: E402
from kuka_rl.training.episode import rollout  # noqa: E402
from kuka_rl.training.evaluate import EVAL_SEED_OFFSET, evaluate, load_acting_policy  # noqa: E402
from kuka_rl.training.workers import ordered_map  # noqa: E402

DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[1] / "kuka_rl" / "assets" / "shipped_policy.json"


def aimed_controller(names: tuple[str, ...], offset: tuple[float, float], extra_yaw: float):
    """The footprint controller aimed at the footprint's centre + ``offset`` (m) and turned ``extra_yaw`` (rad)
    past its target yaw."""
    return lambda features: scripted_action(features, True, names, aim=offset, extra_yaw=extra_yaw)


def search_grid(yaws: int, offset_m: float) -> list[tuple[tuple[float, float], float]]:
    """(offset, extra yaw) pairs: the centre first, then the rest of the 3 x 3 offsets, each with every yaw."""
    steps = (0.0, -offset_m, offset_m)
    offsets = list(itertools.product(steps, steps))
    return [(o, k * math.pi / yaws) for o in offsets for k in range(yaws)]


def _config(checkpoint: str):
    config, agent, _ = load_acting_policy(checkpoint)
    if not (config.sim.height_hack and config.sim.include_object_footprint):
        raise SystemExit(f"{checkpoint}: the search needs the height hack and the footprint features")
    return config, agent


def search_scene(checkpoint: str, split: str, seed: int, episode: int, yaws: int, offset_m: float) -> int:
    """Grasps of the search grid on one evaluation scene (a top-level function: a worker process runs it)."""
    config, _ = _config(checkpoint)
    names = sim_feature_names(config)
    env = make_env(config, objects=split, physics="exact")
    try:
        return sum(int(rollout(env, aimed_controller(names, offset, yaw), seed=episode_seed(seed + EVAL_SEED_OFFSET,
                                                                                               episode))[0].success)
                   for offset, yaw in search_grid(yaws, offset_m))
    finally:
        env.close()


def _rate(successes: int, n: int) -> str:
    low, high = wilson_interval(successes, n)
    return f"{successes}/{n} = {successes / n:.3f} [{low:.3f}, {high:.3f}]"


def scenes_of_object(checkpoint: str, split: str, episodes: int, seed: int, object_id: int) -> list[int]:
    """The evaluation scenes (episode indices) whose object is ``object_id``: each scene's reset, as evaluate's."""
    config, _ = _config(checkpoint)
    env = make_env(config, objects=split, physics="exact")
    try:
        return [e for e in range(episodes)
                if env.reset(seed=episode_seed(seed + EVAL_SEED_OFFSET, e))[1]["object_id"] == object_id]
    finally:
        env.close()


def search_scenes(args: argparse.Namespace, scenes: list[int]) -> list[int]:
    """The grid's grasps on each of ``scenes``, printed as each comes (a long search shows its progress)."""
    grid = len(search_grid(args.yaws, args.offset_m))
    tasks = [(args.checkpoint, args.split, args.seed, e, args.yaws, args.offset_m) for e in scenes]
    grasps = []
    for episode, count in zip(scenes, ordered_map(search_scene, tasks, args.workers, "search"), strict=True):
        print(f"  scene {episode:4d}: {count}/{grid} grasps of the search", flush=True)
        grasps.append(count)
    return grasps


def search_object(args: argparse.Namespace) -> int:
    """Every scene of one object, grasped or not: how few poses hold it, whatever a policy did there."""
    scenes = scenes_of_object(args.checkpoint, args.split, args.episodes, args.seed, args.object)
    grid = len(search_grid(args.yaws, args.offset_m))
    print(f"object {args.object} on {args.split} (seed {args.seed}, exact physics): {len(scenes)} of "
          f"{args.episodes} scenes, {grid} grasps each", flush=True)
    grasps = search_scenes(args, scenes)
    if scenes:
        print(f"scenes with a grasping pose: {sum(g > 0 for g in grasps)} of {len(scenes)}; "
              f"grasping poses: {_rate(sum(grasps), grid * len(scenes))}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--checkpoint", default=str(DEFAULT_CHECKPOINT))
    parser.add_argument("--split", default="default", choices=["default", "test", "train", "mix"])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--yaws", type=int, default=8)
    parser.add_argument("--offset-m", type=float, default=0.012)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--object", type=int, default=None, metavar="ID",
                        help="search every scene of this object instead of the policy's misses")
    args = parser.parse_args(argv)
    if args.episodes < 1 or args.yaws < 1 or args.workers < 1 or not 0 <= args.offset_m <= 0.05:
        parser.error("--episodes, --yaws and --workers must be >= 1, --offset-m within [0, 0.05]")
    _config(args.checkpoint)  # before the policy's episodes: a policy the search cannot aim for fails at once
    if args.object is not None:
        if args.object not in resolve_object_ids(args.split):
            parser.error(f"--object {args.object} is not in the {args.split} objects")
        return search_object(args)
    outcomes = evaluate(args.checkpoint, args.split, args.episodes, args.seed, workers=args.workers).outcomes
    missed = [e for e, ok in enumerate(outcomes) if not ok]
    grid = len(search_grid(args.yaws, args.offset_m))
    print(f"policy {args.checkpoint} on {args.split} (seed {args.seed}, exact physics): "
          f"{_rate(sum(outcomes), len(outcomes))}; searching {len(missed)} missed scenes, {grid} grasps each",
          flush=True)
    rescued = sum(grasps > 0 for grasps in search_scenes(args, missed))
    print(f"rescued by the search: {rescued} of {len(missed)} missed scenes")
    print(f"policy or search: {_rate(sum(outcomes) + rescued, len(outcomes))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
