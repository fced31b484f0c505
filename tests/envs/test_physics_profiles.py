"""Physics profiles: the fast profile's mechanics, and the fidelity statistics on samples with known answers."""

import dataclasses

import numpy as np
import pybullet as p
import pytest

from kuka_rl.envs import KukaGraspEnv
from kuka_rl.envs import kuka_grasp_env as env_module
from kuka_rl.envs.physics import (
    PHYSICS_NAMES,
    PROFILES,
    PhysicsProfile,
    agreement,
    at_rest,
    compare_outcomes,
    paired_z,
    resolve_physics,
    two_proportion_z,
    wilson_interval,
)
from kuka_rl.envs.scripted import scripted_action
from kuka_rl.training.common import wilson_interval as training_wilson_interval

# ------------------------------------------------------------------------------- statistics


def test_wilson_interval_known_values():
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)
    assert wilson_interval(0, 0) == (0.0, 1.0)
    for successes, n in ((3, 7), (61, 100), (250, 500)):
        assert wilson_interval(successes, n) == training_wilson_interval(successes, n)


def test_two_proportion_z_known_values():
    # pooled p = 0.55: z = 0.1 / sqrt(0.55 * 0.45 * (1/100 + 1/100)) = 1.4213
    assert two_proportion_z(50, 100, 60, 100) == pytest.approx(1.4213, abs=1e-4)
    assert two_proportion_z(60, 100, 50, 100) == pytest.approx(-1.4213, abs=1e-4)
    # unequal sizes: pooled 95/150, z = (0.7 - 0.5) / sqrt(pooled (1 - pooled) (1/50 + 1/100)) = 2.3962
    assert two_proportion_z(25, 50, 70, 100) == pytest.approx(2.3962, abs=1e-4)
    assert two_proportion_z(0, 10, 0, 10) == 0.0
    assert two_proportion_z(10, 10, 10, 10) == 0.0
    with pytest.raises(ValueError, match="size"):
        two_proportion_z(0, 0, 1, 10)


def test_paired_z_known_values():
    assert paired_z(3, 20) == pytest.approx(17 / 23**0.5)  # 3.5448
    assert paired_z(20, 3) == pytest.approx(-3.5448, abs=1e-4)
    assert paired_z(0, 0) == 0.0
    assert paired_z(0, 4) == 2.0


def test_agreement_and_comparison():
    exact = [1, 0, 1, 1, 0, 0, 1, 0]
    fast = [1, 1, 1, 0, 0, 0, 1, 0]
    assert agreement(exact, fast) == 0.75
    assert agreement([True, False], [1, 0]) == 1.0
    with pytest.raises(ValueError, match="paired"):
        agreement([1, 0], [1])
    with pytest.raises(ValueError, match="paired"):
        agreement([], [])
    result = compare_outcomes(exact, fast)
    assert result["scenes"] == 8
    assert result["reference"]["successes"] == 4 and result["candidate"]["successes"] == 4
    assert result["z"] == 0.0 and result["agreement"] == 0.75
    assert result["only_reference"] == 1 and result["only_candidate"] == 1 and result["paired_z"] == 0.0
    assert result["candidate"]["interval_95"] == pytest.approx(list(wilson_interval(4, 8)))


# ------------------------------------------------------------------------------- profiles


def test_exact_profile_is_the_stock_physics():
    exact = PROFILES["exact"]
    assert exact.solver_iterations == env_module.SOLVER_ITERATIONS == 150
    assert exact.settle_steps == env_module.SETTLE_STEPS == 500
    assert exact.grasp_close_steps == env_module.GRASP_CLOSE_STEPS == 500
    assert exact.grasp_lift_steps == env_module.GRASP_LIFT_STEPS == 500
    assert not exact.settle_until_rest
    fast = PROFILES["fast"]
    assert fast.solver_iterations < exact.solver_iterations
    assert fast.settle_until_rest and fast.settle_steps <= exact.settle_steps
    assert fast.grasp_close_steps + fast.grasp_lift_steps < exact.grasp_close_steps + exact.grasp_lift_steps


def test_bad_physics_name_is_a_clear_error():
    with pytest.raises(ValueError, match=r"unknown physics 'turbo'.*'exact', 'fast'"):
        KukaGraspEnv(physics="turbo")
    with pytest.raises(ValueError, match="unknown physics"):
        resolve_physics(None)
    with pytest.raises(ValueError, match="settle_steps must be an integer >= 1"):
        PhysicsProfile(solver_iterations=50, settle_steps=0, grasp_close_steps=200, grasp_lift_steps=500)
    with pytest.raises(ValueError, match="settle_until_rest must be a bool"):
        PhysicsProfile(solver_iterations=50, settle_steps=9, grasp_close_steps=200, grasp_lift_steps=500,
                       settle_until_rest=1)
    for bad in ((0.0, 1.0), (1.5, 1.2), (1.0,), (1.0, float("inf")), [0.5, 1.0], (True, 1.0)):
        with pytest.raises(ValueError, match="object_mass_scale must be \\(low, high\\)"):
            PhysicsProfile(solver_iterations=50, settle_steps=9, grasp_close_steps=200, grasp_lift_steps=500,
                           object_mass_scale=bad)
    assert PHYSICS_NAMES == ("exact", "fast", "fast_randomized")


def test_only_the_randomized_profile_draws_object_dynamics():
    assert not PROFILES["exact"].randomizes_objects and not PROFILES["fast"].randomizes_objects
    randomized = PROFILES["fast_randomized"]
    assert randomized.randomizes_objects
    # otherwise the fast profile: the same costs per phase
    assert dataclasses.replace(randomized, object_mass_scale=(1.0, 1.0), object_friction_scale=(1.0, 1.0)) \
        == PROFILES["fast"]


@pytest.fixture(scope="module")
def envs():
    made = {name: KukaGraspEnv(objects="train", physics=name) for name in PHYSICS_NAMES}
    yield made
    for env in made.values():
        env.close()


def test_default_is_exact_and_the_solver_is_configured(envs):
    default = KukaGraspEnv()
    try:
        assert default.physics == PROFILES["exact"]
    finally:
        default.close()
    for name, env in envs.items():
        engine = p.getPhysicsEngineParameters(physicsClientId=env._client)
        assert engine["numSolverIterations"] == PROFILES[name].solver_iterations


@pytest.mark.parametrize(
    "kwargs", [{}, {"height_hack": False}, {"action_type": "discrete"}, {"include_object_yaw": True}]
)
def test_fast_has_the_same_spaces(kwargs):
    exact, fast = KukaGraspEnv(**kwargs), KukaGraspEnv(physics="fast", **kwargs)
    try:
        assert fast.observation_space == exact.observation_space
        assert fast.action_space == exact.action_space
        assert fast.feature_names == exact.feature_names
    finally:
        exact.close()
        fast.close()


def test_fast_draws_the_same_scenes(envs):
    for seed in range(5):
        drops = [env.sample_drops(np.random.default_rng(seed)) for env in envs.values()]
        assert all(d == drops[0] for d in drops)
        infos = [env.reset(seed=seed)[1] for env in envs.values()]
        assert all(i["object_ids"] == infos[0]["object_ids"] for i in infos)


def _object_dynamics(env) -> tuple[float, float]:
    mass, friction = p.getDynamicsInfo(env._object_uids[0], -1, physicsClientId=env._client)[:2]
    return mass, friction


def test_randomized_profile_scales_each_objects_mass_and_friction_per_episode(envs):
    """The URDF's values (as "fast" loads them) times factors within the profile's ranges, new each episode,
    the same for the same seed, and never compounded over episodes."""
    fast, randomized = envs["fast"], envs["fast_randomized"]
    (m_low, m_high), (f_low, f_high) = (PROFILES["fast_randomized"].object_mass_scale,
                                        PROFILES["fast_randomized"].object_friction_scale)
    ratios = []
    for seed in range(6):
        fast.reset(seed=seed)
        randomized.reset(seed=seed)
        (mass, friction), (r_mass, r_friction) = _object_dynamics(fast), _object_dynamics(randomized)
        assert m_low <= r_mass / mass <= m_high and f_low <= r_friction / friction <= f_high
        ratios.append((r_mass / mass, r_friction / friction))
    assert len({round(m, 6) for m, _ in ratios}) == 6 and len({round(f, 6) for _, f in ratios}) == 6
    fast.reset(seed=0)
    randomized.reset(seed=0)
    assert _object_dynamics(randomized)[0] / _object_dynamics(fast)[0] == pytest.approx(ratios[0][0])


class StepCounter:
    def __init__(self, monkeypatch):
        self.steps = 0
        real_step = p.stepSimulation

        def counted(*args, **kwargs):
            self.steps += 1
            return real_step(*args, **kwargs)

        monkeypatch.setattr(env_module.p, "stepSimulation", counted)

    def take(self) -> int:
        steps, self.steps = self.steps, 0
        return steps


def scripted_episode(env, counter, drops):
    counter.take()
    obs, _ = env.reset(options={"drops": drops})
    reset_steps, done = counter.take(), False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(scripted_action(obs))
        done = terminated or truncated
    return reset_steps, counter.take(), reward


def test_fast_runs_fewer_physics_steps(envs, monkeypatch):
    counter = StepCounter(monkeypatch)
    totals = {name: 0 for name in envs}
    for seed in range(4):
        drops = envs["exact"].sample_drops(np.random.default_rng(200 + seed))
        for name, env in envs.items():
            reset_steps, episode_steps, _ = scripted_episode(env, counter, drops)
            profile = PROFILES[name]
            # arm home, then the object's settling (all of it, or until the object is at rest)
            if profile.settle_until_rest:
                assert reset_steps <= 1 + profile.settle_steps
            else:
                assert reset_steps == 1 + profile.settle_steps
            # the 8 actions run at most 7 x 80 + 1 steps, the grasp at most close + lift steps
            assert episode_steps <= 7 * 80 + 1 + profile.grasp_close_steps + profile.grasp_lift_steps
            totals[name] += reset_steps + episode_steps
    assert totals["fast"] < 0.75 * totals["exact"]


def test_at_rest_limits():
    assert at_rest((0.005, 0.005, 0.0), (0.05, 0.0, 0.05))
    assert not at_rest((0.0, 0.0, -0.011), (0.0, 0.0, 0.0))  # still falling
    assert not at_rest((0.0, 0.0, 0.0), (0.0, 0.2, 0.0))  # still rocking


def test_fast_settling_ends_with_the_object_at_rest(envs, monkeypatch):
    """Settling stops early only at rest; and it does stop early (that is where the time goes)."""
    fast, counter = envs["fast"], StepCounter(monkeypatch)
    stopped_early = 0
    for seed in range(10):
        counter.take()
        fast.reset(seed=seed)
        reset_steps = counter.take()
        if reset_steps < 1 + fast.physics.settle_steps:
            stopped_early += 1
            assert at_rest(*p.getBaseVelocity(fast._object_uids[0], physicsClientId=fast._client)), f"seed {seed}"
    assert stopped_early >= 5


def test_fast_is_deterministic_under_a_seed(envs):
    fast = envs["fast"]
    replay = KukaGraspEnv(objects="train", physics="fast")
    try:
        for seed in (3, 11):
            actions = np.random.default_rng(seed).uniform(-1, 1, (8, 3)).astype(np.float32)
            runs = []
            for env in (fast, replay, fast):  # a second env, and the first one again after another episode
                obs, _ = env.reset(seed=seed)
                observations, rewards, done, t = [obs], [], False, 0
                while not done:
                    obs, reward, terminated, truncated, _ = env.step(actions[t])
                    observations.append(obs)
                    rewards.append(reward)
                    done, t = terminated or truncated, t + 1
                runs.append((np.stack(observations), rewards))
            for observations, rewards in runs[1:]:
                np.testing.assert_array_equal(observations, runs[0][0])
                assert rewards == runs[0][1]
    finally:
        replay.close()
