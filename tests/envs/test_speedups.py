"""The speed-ups do not change the task: same rewards and observations with and without them."""

import numpy as np
import pybullet as p
import pytest

from kuka_rl.envs import KukaGraspEnv
from kuka_rl.envs.scripted import scripted_action


def rollout(env, policy_name, seed):
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    observations, rewards = [obs], []
    done = False
    while not done:
        action = scripted_action(obs) if policy_name == "scripted" else rng.uniform(-1, 1, 3)
        obs, reward, terminated, truncated, _ = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        done = terminated or truncated
    return np.stack(observations), rewards


@pytest.mark.parametrize("policy_name", ["scripted", "random"])
def test_skipping_futile_grasp_steps_changes_nothing(policy_name):
    fast = KukaGraspEnv(objects="train", skip_futile_grasp=True)
    full = KukaGraspEnv(objects="train", skip_futile_grasp=False)
    for seed in range(10):
        obs_fast, rewards_fast = rollout(fast, policy_name, seed)
        obs_full, rewards_full = rollout(full, policy_name, seed)
        np.testing.assert_array_equal(obs_fast, obs_full)
        assert rewards_fast == rewards_full, f"seed {seed}"
    skipped = fast.stats["closes_skipped"] + fast.stats["lifts_skipped"]
    fast.close()
    full.close()
    assert skipped > 0  # the comparison exercised the skip paths


def test_settling_in_the_light_world_equals_settling_beside_the_arm(env):
    env.reset(seed=0)
    drops = env._sample_drops(np.random.default_rng(42))
    light = env.settle(drops)
    # Rebuild the stock situation in the main world: arm at home, objects dropped beside it.
    for uid in env._object_uids:
        p.removeBody(uid, physicsClientId=env._client)
    env._object_uids = []
    env.arm.go_home()
    p.stepSimulation(physicsClientId=env._client)
    main = env.settle(drops, client=env._client)
    for a, b in zip(light, main, strict=True):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_allclose(x, y, atol=1e-9)
    env.reset(seed=0)  # leave the shared env clean


def test_restored_arm_state_equals_a_fresh_settle(env):
    env.reset(seed=0)
    restored = env.arm.joint_positions()
    for uid in env._object_uids:
        p.removeBody(uid, physicsClientId=env._client)
    env._object_uids = []
    env.arm.go_home()
    for _ in range(1 + 500 * env.num_objects):
        p.stepSimulation(physicsClientId=env._client)
    np.testing.assert_allclose(env.arm.joint_positions(), restored, atol=1e-12)
    env.reset(seed=0)
