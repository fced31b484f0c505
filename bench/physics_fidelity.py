"""Does the "fast" training physics grasp like "exact"? The same scenes, three policies, both profiles.

Every scene is played once per profile with the same drop (`env.sample_drops` from a per-scene seed)
and, for the random policy, the same action sequence. Per policy it prints the success rate in each
profile with a Wilson 95 % interval, the two-proportion z of candidate - exact (the target is
|z| < 2), the share of scenes with the same outcome, and the cost of each profile (milliseconds and
physics steps per episode, measured side by side: each scene runs in every profile in turn in the
same worker).

The paired z (McNemar's, from the scenes whose outcome differs) is printed too: it sees a
systematic shift that the two-proportion z, blind to the pairing, needs far more scenes for.

Same-outcome shares need a yardstick, because grasping is chaotic: "exact, drop +1 mm" replays
every scene in exact physics with the object dropped 1 mm further along x (`--baseline-shift`), so
its agreement with exact is what a perturbation far below any policy's precision already costs.

  python bench/physics_fidelity.py --json docs/results/physics_fidelity.json   # 500 scenes, as in the docs
  python bench/physics_fidelity.py --scenes 40 --policies scripted             # a quick look
  python bench/physics_fidelity.py --scenes 200 --candidate fast \\
      --candidate solver_iterations=30,settle_steps=150,grasp_close_steps=200  # try other settings
  python bench/physics_fidelity.py --scenes 300 --policies scripted --objects mix --candidate fast \\
      --candidate fast_randomized --candidate solver_iterations=30,object_mass_scale=0.5:3   # randomized dynamics

Policies: "scripted" (`kuka_rl.envs.scripted`: move over the object), "random" (uniform actions,
a fixed seed per scene), "shipped" (the packaged trained policy, greedy, on its own env settings), "trained"
(``--trained PATH``: a run directory, checkpoint or policy file, greedy; e.g. a policy trained in the fast
physics, for the issue's "within 3 points of its fast evaluation" check).

  python bench/physics_fidelity.py --scenes 200 --policies trained --trained runs/.../selected_policy.json
  python bench/physics_fidelity.py --scenes 300 --policies shipped --policy-objects test   # on held-out objects
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import os
import platform
import statistics
import sys
import time
from typing import Any

import numpy as np

from kuka_rl.envs.physics import PROFILES, PhysicsProfile, compare_outcomes

POLICIES = ("scripted", "random", "shipped", "trained")
REFERENCE = "exact"
#: An object moving faster than this right after reset has not settled.
AT_REST_SPEED = 0.01  # m/s


@dataclasses.dataclass(frozen=True)
class Variant:
    """One way of playing every scene: a physics profile, optionally with the drop moved along x."""

    label: str
    profile: PhysicsProfile
    drop_shift: float = 0.0  # m


def parse_candidate(spec: str) -> PhysicsProfile:
    """A profile name, or `field=value,...` overriding the "exact" profile's fields."""
    if spec in PROFILES:
        return PROFILES[spec]
    reference = PROFILES[REFERENCE]
    fields = dataclasses.asdict(reference)
    values: dict[str, int | bool | tuple[float, float]] = {}
    for item in spec.split(","):
        key, sep, value = (part.strip() for part in item.partition("="))
        if not sep or key not in fields:
            raise ValueError(f"--candidate {spec!r}: expected a profile name {tuple(PROFILES)} "
                             f"or field=value pairs with fields {sorted(fields)}")
        if isinstance(fields[key], bool):
            if value.lower() not in ("true", "false"):
                raise ValueError(f"--candidate {spec!r}: {key} must be true or false, got {value!r}")
            values[key] = value.lower() == "true"
            continue
        if isinstance(fields[key], tuple | list):  # a scale range, LOW:HIGH
            try:
                low, high = (float(v) for v in value.split(":"))
            except ValueError:
                raise ValueError(f"--candidate {spec!r}: {key} must be LOW:HIGH, got {value!r}") from None
            values[key] = (low, high)
            continue
        try:
            values[key] = int(value)
        except ValueError:
            raise ValueError(f"--candidate {spec!r}: {key} must be an integer, got {value!r}") from None
    return dataclasses.replace(reference, **values)


def profile_label(profile: PhysicsProfile) -> str:
    for name, known in PROFILES.items():
        if known == profile:
            return name
    reference = dataclasses.asdict(PROFILES[REFERENCE])
    return ",".join(f"{k}={v}" for k, v in dataclasses.asdict(profile).items() if v != reference[k])


# ------------------------------------------------------------------------------- worker side

_WORKER: dict[str, Any] = {}


def _count_physics_steps() -> None:
    """Count `p.stepSimulation` calls in this worker process (the envs' only way to advance)."""
    import pybullet as p

    from kuka_rl.envs import kuka_grasp_env

    real_step = p.stepSimulation
    _WORKER["steps"] = 0

    def counted_step(*args, **kwargs):
        _WORKER["steps"] += 1
        return real_step(*args, **kwargs)

    kuka_grasp_env.p.stepSimulation = counted_step


def _acting_policy(path: str) -> tuple[Any, Any]:
    """(config, agent) of a run directory, checkpoint or policy file, as `kuka_rl evaluate` loads it."""
    from kuka_rl.training.evaluate import load_acting_policy

    config, agent, _ = load_acting_policy(path)
    return config, agent


def _make_env(policy: str, objects: str, physics: Any, policy_objects: str | None = None) -> Any:
    """A learnt policy plays the env its config describes (its features; its objects unless
    `policy_objects`, e.g. "test" for the held-out ones); the others `objects`."""
    from kuka_rl.envs import KukaGraspEnv
    from kuka_rl.training.common import make_env

    if policy not in _WORKER["agents"]:
        return KukaGraspEnv(objects=objects, physics=physics)
    return make_env(_WORKER["agents"][policy][0], objects=policy_objects, physics=physics)


def _init_worker(variants: list[Variant], policies: list[str], objects: str, seed: int,
                 trained: str | None = None, policy_objects: str | None = None) -> None:
    import torch

    from kuka_rl.checkpoint import SHIPPED_POLICY

    torch.set_num_threads(1)
    _WORKER["seed"] = seed
    _count_physics_steps()
    _WORKER["agents"] = {}
    if "shipped" in policies:
        _WORKER["agents"]["shipped"] = _acting_policy(str(SHIPPED_POLICY))
    if "trained" in policies:
        _WORKER["agents"]["trained"] = _acting_policy(trained)
    _WORKER["variants"] = variants
    _WORKER["envs"] = {(policy, i): _make_env(policy, objects, variant.profile, policy_objects)
                       for policy in policies for i, variant in enumerate(variants)}


def _actor(policy: str, env, scene_rng: np.random.Generator):
    if policy == "scripted":
        from kuka_rl.envs.scripted import scripted_action

        return lambda obs: scripted_action(obs, env.height_hack)
    if policy == "random":
        env.action_space.seed(int(scene_rng.integers(2**31)))
        return lambda obs: env.action_space.sample()
    from kuka_rl.replay import goal_feature_names
    from kuka_rl.training.common import agent_obs

    config, agent = _WORKER["agents"][policy]
    agent.reset()
    goal_dim = len(goal_feature_names(env.height_hack))
    return lambda obs: agent.act(agent_obs(config, obs, goal_dim), explore=False)


def _episode(policy: str, env, drops: list, scene: int) -> dict[str, Any]:
    import pybullet as p

    start_steps, start = _WORKER["steps"], time.perf_counter()
    # seeded by the scene: a randomizing profile then draws the same dynamics however the scenes are chunked
    obs, _ = env.reset(seed=int(np.random.default_rng([_WORKER["seed"], scene, 2]).integers(2**31)),
                       options={"drops": drops})
    speed = float(np.linalg.norm(p.getBaseVelocity(env._object_uids[0], physicsClientId=env._client)[0]))
    act = _actor(policy, env, np.random.default_rng([_WORKER["seed"], scene, 1]))
    done, info = False, {}
    while not done:
        obs, _, terminated, truncated, info = env.step(act(obs))
        done = terminated or truncated
    return {"success": bool(info["grasp_success"]), "seconds": time.perf_counter() - start,
            "physics_steps": _WORKER["steps"] - start_steps, "settled_speed": speed}


def _shifted(drops: list, dx: float) -> list:
    return [(object_id, (pos[0] + dx, pos[1], pos[2]), orn) for object_id, pos, orn in drops]


def _run_scenes(task: tuple[str, list[int]]) -> tuple[str, list[int], list[list[dict[str, Any]]]]:
    """Each scene in every variant in turn (order alternating), so machine noise hits all alike."""
    policy, scenes = task
    variants = _WORKER["variants"]
    results = []
    for scene in scenes:
        drops = _WORKER["envs"][(policy, 0)].sample_drops(np.random.default_rng([_WORKER["seed"], scene]))
        order = range(len(variants)) if scene % 2 == 0 else reversed(range(len(variants)))
        row: dict[int, dict[str, Any]] = {}
        for i in order:
            row[i] = _episode(policy, _WORKER["envs"][(policy, i)], _shifted(drops, variants[i].drop_shift), scene)
        results.append([row[i] for i in range(len(variants))])
    return policy, scenes, results


# ------------------------------------------------------------------------------- parent side

def summarize(policy: str, labels: list[str], rows: list[list[dict[str, Any]]]) -> dict[str, Any]:
    """Per variant: its cost, and its fidelity against the reference (column 0)."""
    per_variant = []
    for i, name in enumerate(labels):
        column = [row[i] for row in rows]
        per_variant.append({
            "variant": name,
            "success": sum(r["success"] for r in column) / len(column),
            "ms_per_episode": 1000 * statistics.fmean(r["seconds"] for r in column),
            "physics_steps_per_episode": statistics.fmean(r["physics_steps"] for r in column),
            "share_moving_after_reset": sum(r["settled_speed"] > AT_REST_SPEED for r in column) / len(column),
            "outcomes": [int(r["success"]) for r in column],
        })
    reference = per_variant[0]
    comparisons = []
    for other in per_variant[1:]:
        comparison = {"variant": other["variant"], **compare_outcomes(reference["outcomes"], other["outcomes"])}
        comparison["speedup"] = reference["ms_per_episode"] / other["ms_per_episode"]
        comparisons.append(comparison)
    return {"policy": policy, "scenes": len(rows), "variants": per_variant, "comparisons": comparisons}


def report(summary: dict[str, Any]) -> str:
    lines = [f"{summary['policy']} policy, {summary['scenes']} scenes:"]
    width = max(len(v["variant"]) for v in summary["variants"])
    for v in summary["variants"]:
        lines.append(f"  {v['variant']:<{width}s} {v['ms_per_episode']:6.0f} ms/episode, "
                     f"{v['physics_steps_per_episode']:5.0f} physics steps/episode, "
                     f"{v['share_moving_after_reset']:.2f} of objects moving > 1 cm/s after reset")
    for c in summary["comparisons"]:
        ref, other = c["reference"], c["candidate"]
        verdict = "ok" if abs(c["z"]) < 2 else "DIFFERENT"
        lines.append(
            f"  {REFERENCE} {ref['success']:.3f} [{ref['interval_95'][0]:.3f}, {ref['interval_95'][1]:.3f}] vs "
            f"{c['variant']} {other['success']:.3f} [{other['interval_95'][0]:.3f}, {other['interval_95'][1]:.3f}]:"
            f" z = {c['z']:+.2f} ({verdict}), same outcome on {c['agreement']:.3f} of scenes "
            f"({c['only_reference']} succeed only in {REFERENCE}, {c['only_candidate']} only in the other: "
            f"paired z = {c['paired_z']:+.2f}), {c['speedup']:.2f}x faster")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=500, help="scenes per policy (each runs in every profile)")
    parser.add_argument("--policies", default=",".join(POLICIES), help=f"comma-separated, from {POLICIES}")
    parser.add_argument("--seed", type=int, default=0, help="scene seed: scene k drops from seed (seed, k)")
    parser.add_argument("--candidate", action="append",
                        help="profile to compare with exact: a name or field=value,... over exact's fields "
                             "(repeatable; default: fast)")
    parser.add_argument("--baseline-shift", type=float, default=1.0,
                        help="also replay each scene in exact physics with the drop moved by this many mm "
                             "along x, the agreement yardstick (0 = off)")
    parser.add_argument("--objects", default="default", help="object set of the scripted and random policies")
    parser.add_argument("--policy-objects",
                        help="object set of the learnt policies (default: each policy's own; e.g. test)")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (this VM has 2 cores)")
    parser.add_argument("--chunk", type=int, default=10, help="scenes per work unit")
    parser.add_argument("--trained", help="the 'trained' policy: run directory, checkpoint or policy .json")
    parser.add_argument("--json", help="write the results here as JSON")
    args = parser.parse_args(argv)
    policies = [name.strip() for name in args.policies.split(",") if name.strip()]
    if args.trained is None and "trained" in policies:
        if args.policies != parser.get_default("policies"):
            parser.error("--policies trained needs --trained PATH")
        policies.remove("trained")
    unknown = sorted(set(policies) - set(POLICIES))
    if unknown or not policies:
        parser.error(f"--policies: unknown {unknown}, expected a comma-separated subset of {POLICIES}")
    if min(args.scenes, args.workers, args.chunk) < 1:
        parser.error("--scenes, --workers and --chunk must be >= 1")
    if not 0.0 <= args.baseline_shift <= 50.0:
        parser.error(f"--baseline-shift must be between 0 and 50 mm, got {args.baseline_shift}")
    try:
        from kuka_rl.envs.objects import resolve_object_ids

        resolve_object_ids(args.objects)
        if args.policy_objects is not None:
            resolve_object_ids(args.policy_objects)
        candidates = [parse_candidate(spec) for spec in args.candidate or ["fast"]]
    except ValueError as error:
        parser.error(str(error))
    variants = [Variant(REFERENCE, PROFILES[REFERENCE])]
    variants += [Variant(profile_label(profile), profile) for profile in candidates]
    if args.baseline_shift > 0:
        variants.append(Variant(f"{REFERENCE}, drop +{args.baseline_shift:g} mm", PROFILES[REFERENCE],
                                args.baseline_shift / 1000))
    labels = [v.label for v in variants]

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus, python "
          f"{platform.python_version()}; {args.scenes} scenes x {len(variants)} variants x {len(policies)} "
          f"policies on {args.workers} workers", flush=True)
    tasks = [(policy, list(range(first, min(first + args.chunk, args.scenes))))
             for policy in policies for first in range(0, args.scenes, args.chunk)]
    rows: dict[str, dict[int, list]] = {policy: {} for policy in policies}
    start = time.perf_counter()
    context = multiprocessing.get_context("spawn")  # fresh pybullet and torch state per worker
    with context.Pool(args.workers, initializer=_init_worker,
                      initargs=(variants, policies, args.objects, args.seed, args.trained,
                                args.policy_objects)) as pool:
        for done, (policy, scenes, results) in enumerate(pool.imap_unordered(_run_scenes, tasks), 1):
            rows[policy].update(zip(scenes, results, strict=True))
            print(f"  {done}/{len(tasks)} work units, {time.perf_counter() - start:.0f} s", flush=True)

    summaries = [summarize(policy, labels, [rows[policy][s] for s in range(args.scenes)]) for policy in policies]
    print()
    for summary in summaries:
        print(report(summary))
    if args.json:
        result = {
            "command": "python bench/physics_fidelity.py " + " ".join(sys.argv[1:] if argv is None else argv),
            "machine": {"processor": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
                        "python": platform.python_version()},
            "scenes": args.scenes, "seed": args.seed, "objects": args.objects,
            "policy_objects": args.policy_objects, "workers": args.workers,
            "wall_seconds": time.perf_counter() - start,
            "variants": [{"label": v.label, "drop_shift_m": v.drop_shift, **dataclasses.asdict(v.profile)}
                         for v in variants],
            "policies": summaries,
        }
        with open(args.json, "w") as f:
            json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
