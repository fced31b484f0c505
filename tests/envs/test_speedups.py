"""The speed-ups do not change the task: same rewards and observations with and without them."""

import numpy as np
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
