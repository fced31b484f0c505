"""KukaGraspEnv against PyBullet's stock KukaDiverseObjectEnv: the same scene and actions give the same
trajectory, bit for bit, and the same reward (the stock env returns its observation after the lift,
ours before the grasp, so the terminal observation is not compared)."""

import os
import sys

import numpy as np
import pytest

from kuka_rl.envs import KukaGraspEnv
from kuka_rl.envs.scripted import scripted_action

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "bench"))
from stock_env import make_stock_env, reset_stock_to_scene, stock_features  # noqa: E402


@pytest.fixture(scope="module")
def stock():
    return make_stock_env()


def stock_episode(env, drops, policy):
    reset_stock_to_scene(env, drops)
    features = [stock_features(env)]
    done, reward = False, 0.0
    while not done:
        _, reward, done, _ = env.step(policy(features[-1]))
        features.append(stock_features(env))
    return np.stack(features[:-1]), reward


def our_episode(env, drops, policy):
    obs, _ = env.reset(options={"drops": drops})
    observations, done, reward = [obs], False, 0.0
    while not done:
        obs, reward, terminated, truncated, _ = env.step(policy(observations[-1]))
        observations.append(obs)
        done = terminated or truncated
    return np.stack(observations[:-1]), reward


def make_policy(policy_name, actions):
    """A fresh policy per env: the scripted one, or a fixed sequence of float32 actions."""
    steps = iter(actions)
    return scripted_action if policy_name == "scripted" else (lambda features: next(steps))


@pytest.mark.parametrize("policy_name", ["scripted", "random"])
def test_same_scene_and_actions_give_the_stock_trajectory_and_reward(stock, policy_name):
    ours = KukaGraspEnv(objects="train")
    rewards = []
    for scene in range(4):
        drops = ours.sample_drops(np.random.default_rng(100 + scene))
        actions = np.random.default_rng(scene).uniform(-1, 1, (8, 3)).astype(np.float32)
        theirs, their_reward = stock_episode(stock, drops, make_policy(policy_name, actions))
        mine, my_reward = our_episode(ours, drops, make_policy(policy_name, actions))
        np.testing.assert_array_equal(mine, theirs)
        assert my_reward == their_reward, f"scene {scene}"
        rewards.append(my_reward)
    ours.close()
    if policy_name == "scripted":
        assert sum(rewards) >= 1  # the comparison covered successful grasps too
