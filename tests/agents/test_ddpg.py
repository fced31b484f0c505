"""DDPG (report section 4.1): critic target, PER weights, acting, and learning a 1-step bandit."""

import math

import numpy as np
import pytest
import torch

from kuka_rl.agents import DDPG, Batch, DDPGConfig, make_agent
from kuka_rl.agents.noise import GaussianNoise, OrnsteinUhlenbeckNoise


def set_linear(layer: torch.nn.Linear, weight: list[list[float]], bias: list[float]) -> None:
    with torch.no_grad():
        layer.weight.copy_(torch.tensor(weight))
        layer.bias.copy_(torch.tensor(bias))


def test_critic_target_uses_target_actor_and_target_critic():
    """No hidden layers: mu'(s) = tanh(W s + b), Q'(s, a) = w . [s, a] + c, checked by hand."""
    agent = DDPG(2, 1, DDPGConfig(hidden_sizes=(), gamma=0.9))
    set_linear(agent.actor_target.net[0], [[0.5, -1.0]], [0.2])
    set_linear(agent.critic_target.net[0], [[1.0, 2.0, 3.0]], [0.1])
    set_linear(agent.actor.net[0], [[9.0, 9.0]], [9.0])  # the online nets must not enter the target
    set_linear(agent.critic.net[0], [[0.1, 0.2, 0.3]], [0.0])
    batch = Batch(
        obs=np.array([[1.0, 1.0], [2.0, 0.0], [0.5, -1.0]], np.float32),
        action=np.array([[0.5], [-1.0], [0.0]], np.float32),
        reward=np.array([1.0, 0.0, -0.5], np.float32),
        next_obs=np.array([[1.0, 2.0], [0.0, 0.0], [3.0, 1.0]], np.float32),
        done=np.array([0.0, 0.0, 1.0], np.float32),
    )
    expected = []
    for s, a, r, s2, d in zip(batch.obs, batch.action, batch.reward, batch.next_obs, batch.done, strict=True):
        a2 = math.tanh(0.5 * s2[0] - 1.0 * s2[1] + 0.2)
        y = r + 0.9 * (1 - d) * (1.0 * s2[0] + 2.0 * s2[1] + 3.0 * a2 + 0.1)
        q = 0.1 * s[0] + 0.2 * s[1] + 0.3 * a[0]
        expected.append(abs(y - q))
    info = agent.update(batch)
    np.testing.assert_allclose(info["td_errors"], expected, rtol=1e-5)
    assert info["td_errors"].dtype == np.float32 and info["td_errors"].shape == (3,)
    assert info["critic_loss"] == pytest.approx(float(np.mean(np.square(expected))), rel=1e-5)
    assert set(info) == {"critic_loss", "actor_loss", "q_mean", "td_errors"}


def test_targets_follow_online_nets_by_polyak(rng, make_batch):
    agent = DDPG(3, 2, DDPGConfig(hidden_sizes=(8,), tau=0.25))
    before = [p.clone() for p in agent.actor_target.parameters()]
    agent.update(make_batch(rng, 16, 3, 2))
    for t, s, b in zip(agent.actor_target.parameters(), agent.actor.parameters(), before, strict=True):
        torch.testing.assert_close(t, 0.25 * s + 0.75 * b)
    assert all(p.requires_grad for p in agent.critic.parameters())  # unfrozen after the actor step


def test_act_bounds_and_noise():
    agent = DDPG(4, 3, DDPGConfig(hidden_sizes=(16,)))
    obs = np.random.default_rng(0).standard_normal((256, 4)).astype(np.float32)
    greedy = agent.act(obs, explore=False)
    np.testing.assert_array_equal(greedy, agent.act(obs, explore=False))
    noisy = agent.act(obs, explore=True)  # report: mu(s) + N(0, 1), clipped
    assert noisy.dtype == greedy.dtype == np.float32 and noisy.shape == (256, 3)
    assert np.all(np.abs(noisy) <= 1.0) and np.any(np.abs(noisy) == 1.0)
    assert np.std(noisy - greedy) > 0.3
    assert isinstance(agent.noise, GaussianNoise) and agent.noise.sigma == 1.0
    assert agent.act(obs[0]).shape == (3,)


def test_ou_noise_option_and_reset():
    agent = make_agent("ddpg", 2, 1, hidden_sizes=[8], noise="ou", noise_sigma=0.2)
    assert isinstance(agent.noise, OrnsteinUhlenbeckNoise)
    agent.act(np.zeros(2, np.float32))
    assert agent.noise._x is not None
    agent.reset()
    assert agent.noise._x is None
    quiet = make_agent("ddpg", 2, 1, hidden_sizes=[8], noise="none")
    np.testing.assert_array_equal(quiet.act(np.ones(2, np.float32)), quiet.act(np.ones(2, np.float32), False))


def test_learns_a_one_step_bandit():
    """reward = -(a - 0.5)^2, every episode one step: the actor must move from ~0 to ~0.5."""
    agent = DDPG(1, 1, DDPGConfig(hidden_sizes=(64, 64), actor_lr=3e-4), seed=0)
    rng = np.random.default_rng(0)
    obs = np.ones((128, 1), np.float32)
    start = float(agent.act(obs[0], explore=False)[0])
    for _ in range(400):
        action = rng.uniform(-1, 1, (128, 1)).astype(np.float32)
        agent.update(Batch(obs, action, -((action[:, 0] - 0.5) ** 2), obs, np.ones(128, np.float32)))
    final = float(agent.act(obs[0], explore=False)[0])
    assert abs(start) < 0.05
    assert abs(final - 0.5) < 0.1
