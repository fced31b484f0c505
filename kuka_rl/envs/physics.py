"""Physics profiles of `KukaGraspEnv` and the statistics that say whether two profiles agree.

"exact" is the stock env's physics, bit for bit. "fast" is a training profile: fewer solver
iterations, settling only until the objects are at rest and a shorter close, chosen by measurement
(`bench/physics_fidelity.py`, docs/environment.md "Fast training physics"). It is not bitwise
equal to "exact"; its contract is statistical: on the same scenes a policy's success rate must not
differ by a two-proportion |z| >= 2. "fast_randomized" is "fast" with each dropped object's mass (not its
inertia tensor) and friction scaled by a random factor per episode, domain randomization (Tobin et al. 2017; Peng
et al. 2018) for training only: a grasp learnt to hold over a range of dynamics should have margin (measured: the
shipped config trained in it grasps no more often, docs/results.md). The time step and the action repeat are the
same in every profile, so the control period a policy learns under never changes.

No pybullet import here: configs and the ROS nodes validate a profile name without a simulator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any


@dataclass(frozen=True)
class PhysicsProfile:
    """How much simulation the env spends on each phase of an episode."""

    #: PyBullet `numSolverIterations`: contact and joint constraint iterations per step.
    solver_iterations: int
    #: Steps each dropped object falls and settles in the tray during reset (at most, with `settle_until_rest`).
    settle_steps: int
    #: Steps of the scripted grasp's closing phase (the fingers reach closed after 100).
    grasp_close_steps: int
    #: Steps of the scripted lift (the target rises 1 mm per step; the object must end above 0.2 m).
    grasp_lift_steps: int
    #: End the settling early once every object is at rest (`at_rest`) at two checks in a row.
    settle_until_rest: bool = False
    #: (low, high): each dropped object's mass is its URDF's times a log-uniform factor in this range, drawn per
    #: episode; (1, 1) leaves it (and the env's random stream) untouched.
    object_mass_scale: tuple[float, float] = (1.0, 1.0)
    #: (low, high): the same for the object's lateral friction, a uniform factor.
    object_friction_scale: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if name == "settle_until_rest":
                if not isinstance(value, bool):
                    raise ValueError(f"PhysicsProfile.settle_until_rest must be a bool, got {value!r}")
            elif name in ("object_mass_scale", "object_friction_scale"):
                if not _is_scale_range(value):
                    raise ValueError(f"PhysicsProfile.{name} must be (low, high) with 0 < low <= high, got {value!r}")
            elif isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"PhysicsProfile.{name} must be an integer >= 1, got {value!r}")

    @property
    def randomizes_objects(self) -> bool:
        """Does a reset draw object dynamics (and so take numbers from the env's random stream)?"""
        return self.object_mass_scale != (1.0, 1.0) or self.object_friction_scale != (1.0, 1.0)


def _is_scale_range(value: Any) -> bool:
    return (isinstance(value, tuple) and len(value) == 2
            and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value)
            and 0 < value[0] <= value[1])


PROFILES: dict[str, PhysicsProfile] = {
    # the stock KukaDiverseObjectEnv
    "exact": PhysicsProfile(solver_iterations=150, settle_steps=500, grasp_close_steps=500, grasp_lift_steps=500),
    # chosen by bench/physics_fidelity.py, docs/environment.md "Fast training physics"
    "fast": PhysicsProfile(solver_iterations=30, settle_steps=500, grasp_close_steps=100, grasp_lift_steps=500,
                           settle_until_rest=True),
    # "fast" with each object 0.67-1.5x as heavy and 0.7-1.1x as grippy as its URDF says (training only)
    "fast_randomized": PhysicsProfile(solver_iterations=30, settle_steps=500, grasp_close_steps=100,
                                      grasp_lift_steps=500, settle_until_rest=True,
                                      object_mass_scale=(2 / 3, 1.5), object_friction_scale=(0.7, 1.1)),
}
PHYSICS_NAMES = tuple(PROFILES)

#: Settling checks for rest every this many steps; at rest = slower than both limits.
REST_CHECK_EVERY = 10
REST_SPEED = 0.01  # m/s
REST_SPIN = 0.1  # rad/s


def at_rest(linear_velocity: Sequence[float], angular_velocity: Sequence[float]) -> bool:
    """Is a body (its base velocities, world frame) at rest for settling purposes?"""
    return math.hypot(*linear_velocity) < REST_SPEED and math.hypot(*angular_velocity) < REST_SPIN


def resolve_physics(physics: str | PhysicsProfile) -> PhysicsProfile:
    """The profile named `physics` (or `physics` itself, for benchmarks trying a candidate)."""
    if isinstance(physics, PhysicsProfile):
        return physics
    if not isinstance(physics, str) or physics not in PROFILES:
        raise ValueError(f"unknown physics {physics!r}: expected one of {PHYSICS_NAMES}")
    return PROFILES[physics]


# ------------------------------------------------------------------------ fidelity statistics

Z_95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (95 % by default); (0, 1) for n = 0."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def two_proportion_z(successes_a: int, n_a: int, successes_b: int, n_b: int) -> float:
    """Pooled two-proportion z statistic of p_b - p_a; 0 when both samples are all 0 or all 1."""
    if n_a < 1 or n_b < 1:
        raise ValueError(f"two_proportion_z needs samples of size >= 1, got {n_a} and {n_b}")
    pooled = (successes_a + successes_b) / (n_a + n_b)
    variance = pooled * (1 - pooled) * (1 / n_a + 1 / n_b)
    if variance == 0.0:
        return 0.0
    return (successes_b / n_b - successes_a / n_a) / math.sqrt(variance)


def agreement(outcomes_a: Sequence[bool], outcomes_b: Sequence[bool]) -> float:
    """Share of paired scenes with the same outcome in both samples."""
    if len(outcomes_a) != len(outcomes_b) or not outcomes_a:
        raise ValueError(f"agreement needs two non-empty paired samples, got {len(outcomes_a)} and {len(outcomes_b)}")
    return sum(bool(a) == bool(b) for a, b in zip(outcomes_a, outcomes_b, strict=True)) / len(outcomes_a)


def paired_z(only_reference: int, only_candidate: int) -> float:
    """McNemar's z of paired outcomes from the scenes that differ: (c - b) / sqrt(b + c); 0 if none differ.

    Far more sensitive to a systematic shift than `two_proportion_z`, which ignores the pairing.
    """
    discordant = only_reference + only_candidate
    return 0.0 if discordant == 0 else (only_candidate - only_reference) / math.sqrt(discordant)


def compare_outcomes(reference: Sequence[bool], candidate: Sequence[bool]) -> dict[str, Any]:
    """Success of each paired sample with Wilson intervals, z of candidate - reference, agreement."""
    n = len(reference)
    agree = agreement(reference, candidate)
    s_ref, s_cand = sum(map(bool, reference)), sum(map(bool, candidate))
    # scenes that succeed in only one of the two
    only_ref = sum(bool(a) and not bool(b) for a, b in zip(reference, candidate, strict=True))
    only_cand = sum(bool(b) and not bool(a) for a, b in zip(reference, candidate, strict=True))
    return {
        "scenes": n,
        "reference": {"successes": s_ref, "success": s_ref / n, "interval_95": list(wilson_interval(s_ref, n))},
        "candidate": {"successes": s_cand, "success": s_cand / n, "interval_95": list(wilson_interval(s_cand, n))},
        "z": two_proportion_z(s_ref, n, s_cand, n),
        "agreement": agree,
        "only_reference": only_ref,
        "only_candidate": only_cand,
        "paired_z": paired_z(only_ref, only_cand),
    }
