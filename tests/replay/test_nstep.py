"""n-step returns: the sums, the bootstrap state, the dropped cut-off tail, and the agent's gamma^n."""

import numpy as np
import pytest

from kuka_rl.config import load_config, method_config_path
from kuka_rl.replay.nstep import n_step_transitions
from kuka_rl.training.learning import agent_hyperparams, base_gamma


def _episodes(rewards_per_episode):
    rows = [(r, float(i == len(ep) - 1)) for ep in rewards_per_episode for i, r in enumerate(ep)]
    t = len(rows)
    return {"obs": np.arange(t, dtype=np.float32)[:, None], "next_obs": np.arange(1, t + 1, dtype=np.float32)[:, None],
            "action": np.zeros((t, 3), dtype=np.float32), "reward": np.array([r for r, _ in rows], np.float32),
            "done": np.array([d for _, d in rows], np.float32), "object_id": np.arange(t)}


def test_three_step_returns_bootstrap_from_three_steps_ahead_or_stop_at_the_terminal():
    out = n_step_transitions(_episodes([[0, 0, 0, 0, 1]]), 3, 0.5)
    np.testing.assert_array_equal(out["obs"][:, 0], [0, 1, 2, 3, 4])
    np.testing.assert_allclose(out["reward"], [0, 0, 0.25, 0.5, 1.0])  # gamma^k r_{t+k}, k < 3
    np.testing.assert_array_equal(out["next_obs"][:, 0], [3, 4, 5, 5, 5])  # s_{t+3}, or the terminal one
    np.testing.assert_array_equal(out["done"], [0, 0, 1, 1, 1])
    np.testing.assert_array_equal(out["object_id"], [0, 1, 2, 3, 4])


def test_episodes_do_not_leak_into_each_other_and_a_cut_off_tail_is_dropped():
    arrays = _episodes([[0, 1], [0, 0, 0, 0]])
    arrays["done"][-1] = 0  # the second episode is cut off (a burn-in file's end)
    out = n_step_transitions(arrays, 3, 0.9)
    np.testing.assert_array_equal(out["obs"][:, 0], [0, 1, 2, 3])  # t = 4, 5 lack 3 steps and a terminal
    np.testing.assert_allclose(out["reward"], [0.9, 1.0, 0.0, 0.0])
    np.testing.assert_array_equal(out["done"], [1, 1, 0, 0])


def test_one_step_is_the_identity_and_the_horizon_is_monte_carlo():
    arrays = _episodes([[0, 0, 1]])
    same = n_step_transitions(arrays, 1, 0.99)
    for key in arrays:
        np.testing.assert_array_equal(same[key], arrays[key])
    mc = n_step_transitions(arrays, 8, 0.99)
    np.testing.assert_allclose(mc["reward"], [0.99 ** 2, 0.99, 1.0], rtol=1e-6)
    assert np.all(mc["done"] == 1)
    with pytest.raises(ValueError):
        n_step_transitions(arrays, 0, 0.99)


def test_the_agent_bootstraps_with_gamma_to_the_n():
    config = load_config(method_config_path("td3"), {"learner_node.n_step": 3})
    assert agent_hyperparams(config)["gamma"] == pytest.approx(base_gamma(config) ** 3)
    assert "gamma" not in agent_hyperparams(load_config(method_config_path("td3")))
    with pytest.raises(ValueError, match="n_step"):
        load_config(method_config_path("ddpg_her"), {"learner_node.n_step": 3})
