"""Double DQN: the target's action comes from the online net, its value from the target net."""

import numpy as np
import pytest
import torch

from kuka_rl.agents import DDQN, Batch, DDQNConfig


def linear_ddqn(**kw) -> DDQN:
    """obs_dim 2, 3 actions, no hidden layer: Q(s) = W s, so values are easy to set by hand."""
    agent = DDQN(2, 3, DDQNConfig(hidden_sizes=(), gamma=0.9, **kw))
    with torch.no_grad():
        online, target = agent.q.net[0], agent.q_target.net[0]
        online.bias.zero_()
        target.bias.zero_()
        # column 0 answers s' = [1, 0]; column 1 answers s = [0, 1]
        online.weight.copy_(torch.tensor([[1.0, 0.0], [3.0, 0.0], [2.0, -1.0]]))  # argmax_a Q(s') = 1
        target.weight.copy_(torch.tensor([[5.0, 0.0], [0.5, 0.0], [4.0, 0.0]]))  # argmax_a Q'(s') = 0
    return agent


def chain_batch(done: float) -> Batch:
    return Batch(
        obs=np.array([[0.0, 1.0]], np.float32),
        action=np.array([2]),
        reward=np.array([1.0], np.float32),
        next_obs=np.array([[1.0, 0.0]], np.float32),
        done=np.array([done], np.float32),
    )


def test_target_uses_online_argmax_and_target_value():
    agent = linear_ddqn()
    q_sa = -1.0  # online Q(s, a=2)
    y_double = 1.0 + 0.9 * 0.5  # Q_target(s', argmax_a Q_online(s', a) = 1) = 0.5
    # Not DQN's r + gamma max_a Q_target(s', a) = 1 + 0.9 * 5, nor the online net's own value 1 + 0.9 * 3.
    info = agent.update(chain_batch(done=0.0))
    np.testing.assert_allclose(info["td_errors"], [abs(y_double - q_sa)], rtol=1e-6)


def test_terminal_transitions_bootstrap_nothing():
    info = linear_ddqn().update(chain_batch(done=1.0))
    np.testing.assert_allclose(info["td_errors"], [abs(1.0 - (-1.0))], rtol=1e-6)


@pytest.mark.parametrize(("loss", "expected"), [("huber", 2.45 - 0.5), ("mse", 2.45**2)])
def test_loss_choice(loss, expected):
    info = linear_ddqn(loss=loss).update(chain_batch(done=0.0))  # |td| = 2.45
    assert info["loss"] == pytest.approx(expected, rel=1e-5)


def test_unknown_loss_is_refused():
    with pytest.raises(ValueError, match="huber, mse"):
        DDQN(2, 3, DDQNConfig(loss="l1"))


def test_hard_target_update_every_interval(rng, make_batch):
    agent = DDQN(3, 2, DDQNConfig(hidden_sizes=(8,), target_update_interval=3))
    initial = [p.clone() for p in agent.q_target.parameters()]
    for step in range(1, 4):
        agent.update(make_batch(rng, 16, 3, 2, discrete=True))
        synced = all(torch.equal(t, o) for t, o in zip(agent.q_target.parameters(), agent.q.parameters(), strict=True))
        unchanged = all(torch.equal(t, i) for t, i in zip(agent.q_target.parameters(), initial, strict=True))
        assert (synced, unchanged) == ((True, False) if step == 3 else (False, True))


def test_epsilon_decays_linearly_with_exploring_steps():
    agent = DDQN(2, 3, DDQNConfig(hidden_sizes=(8,), eps_start=1.0, eps_end=0.1, eps_decay_steps=100))
    assert agent.epsilon == 1.0
    agent.act(np.zeros((50, 2), np.float32), explore=True)
    assert agent.epsilon == pytest.approx(0.55)
    agent.act(np.zeros((50, 2), np.float32), explore=False)  # greedy acting does not count
    assert agent.epsilon == pytest.approx(0.55)
    agent.act(np.zeros((500, 2), np.float32), explore=True)
    assert agent.epsilon == pytest.approx(0.1)


def test_act_is_greedy_without_exploration_and_random_with_full_epsilon(rng):
    agent = DDQN(4, 5, DDQNConfig(hidden_sizes=(16,), eps_decay_steps=10**9))  # epsilon stays ~1
    obs = rng.standard_normal((400, 4), dtype=np.float32)
    greedy = agent.act(obs, explore=False)
    expected = agent.q(torch.from_numpy(obs)).argmax(1).numpy()
    np.testing.assert_array_equal(greedy, expected)
    explored = agent.act(obs, explore=True)
    assert explored.dtype == np.int64 and explored.shape == (400,)
    assert set(explored.tolist()) == set(range(5))
    single = agent.act(obs[0], explore=False)
    assert single.shape == () and single == expected[0]


def test_learns_q_values_of_a_two_state_chain():
    """s0 -right-> s1 -right-> reward 1 (end); left always leads to s0 with reward 0. gamma 0.9:
    Q*(s0) = [0.81, 0.9], Q*(s1) = [0.81, 1]."""
    s0, s1 = [1.0, 0.0], [0.0, 1.0]
    transitions = [(s0, 0, 0.0, s0, 0.0), (s0, 1, 0.0, s1, 0.0), (s1, 0, 0.0, s0, 0.0), (s1, 1, 1.0, s1, 1.0)]
    obs, action, reward, next_obs, done = (np.array(x) for x in zip(*transitions, strict=True))
    batch = Batch(
        obs.astype(np.float32), action, reward.astype(np.float32), next_obs.astype(np.float32), done.astype(np.float32)
    )
    agent = DDQN(2, 2, DDQNConfig(hidden_sizes=(32,), learning_rate=1e-2, target_update_interval=20, gamma=0.9))
    first = agent.update(batch)["loss"]
    for _ in range(400):
        last = agent.update(batch)["loss"]
    q = agent.q(torch.tensor([s0, s1])).detach().numpy()
    np.testing.assert_allclose(q, [[0.81, 0.9], [0.81, 1.0]], atol=0.02)
    np.testing.assert_array_equal(agent.act(np.eye(2, dtype=np.float32), explore=False), [1, 1])
    assert last < 0.01 * first
