"""Tests for HER relabelling: "final" (report §4.3) and "future" (Andrychowicz et al. 2017)."""

import numpy as np
import pytest

from kuka_rl.replay import (
    ReplayBuffer,
    episode_achieved_goals,
    goal_conditioned,
    goal_feature_names,
    relabel_episode,
)

OBS_DIM = 4  # columns 0, 1 play object_dx, object_dy


def make_episode(t_len: int, success: bool = False, seed: int = 0) -> dict[str, np.ndarray]:
    """An episode whose achieved goals (obs columns 0, 1) are far apart (>= 5 cm) from state to state."""
    rng = np.random.default_rng(seed)
    states = rng.normal(size=(t_len + 1, OBS_DIM)).astype(np.float32) * 0.01
    states[:, 0] = 0.05 * np.arange(t_len + 1)  # ag(s_j) = (0.05 j, ...): distinct, decodable
    rewards = np.zeros(t_len, np.float32)
    rewards[-1] = float(success)
    dones = np.zeros(t_len, np.float32)
    dones[-1] = 1.0
    return {
        "obs": states[:-1],
        "actions": rng.uniform(-1, 1, size=(t_len, 3)).astype(np.float32),
        "rewards": rewards,
        "next_obs": states[1:],
        "dones": dones,
        "achieved_goals": episode_achieved_goals(states[:-1], states[1:], [0, 1]),
    }


def test_goal_helpers():
    assert goal_feature_names(True) == ("object_dx", "object_dy")
    assert goal_feature_names(False) == ("object_dx", "object_dy", "object_dz")
    ep = make_episode(3)
    np.testing.assert_array_equal(ep["achieved_goals"][:3], ep["obs"][:, :2])
    np.testing.assert_array_equal(ep["achieved_goals"][3], ep["next_obs"][-1, :2])
    gc = goal_conditioned(ep["obs"], np.array([0.1, 0.2]))
    assert gc.shape == (3, OBS_DIM + 2) and gc.dtype == np.float32
    np.testing.assert_allclose(gc[:, -2:], [[0.1, 0.2]] * 3)


def test_final_relabels_failed_episode():
    t_len = 5
    ep = make_episode(t_len)
    out = relabel_episode(**ep, strategy="final", object_ids=np.full(t_len, 7))
    assert set(out) == {"obs", "action", "reward", "next_obs", "done", "object_id"}
    assert out["obs"].shape == (2 * t_len, OBS_DIM + 2)
    orig, fake = slice(0, t_len), slice(t_len, 2 * t_len)
    # originals: real goal (origin) appended, env rewards kept
    np.testing.assert_array_equal(out["obs"][orig, :OBS_DIM], ep["obs"])
    np.testing.assert_array_equal(out["obs"][orig, OBS_DIM:], 0.0)
    np.testing.assert_array_equal(out["reward"][orig], ep["rewards"])
    # relabelled: goal = terminal state's achieved goal, reward 1 only where it is reached (the last step)
    terminal_goal = ep["achieved_goals"][-1]
    np.testing.assert_array_equal(out["obs"][fake, OBS_DIM:], np.tile(terminal_goal, (t_len, 1)))
    np.testing.assert_array_equal(out["next_obs"][fake, OBS_DIM:], np.tile(terminal_goal, (t_len, 1)))
    np.testing.assert_array_equal(out["obs"][fake, :OBS_DIM], ep["obs"])
    np.testing.assert_array_equal(out["next_obs"][fake, :OBS_DIM], ep["next_obs"])
    np.testing.assert_array_equal(out["reward"][fake], [0, 0, 0, 0, 1])
    np.testing.assert_array_equal(out["action"][fake], ep["actions"])
    np.testing.assert_array_equal(out["done"][fake], ep["dones"])
    np.testing.assert_array_equal(out["object_id"], 7)


def test_final_tolerance_and_real_goal():
    ep = make_episode(4)
    ep["achieved_goals"][2] = ep["achieved_goals"][4] + np.array([0.003, -0.004])  # 5 mm from the goal
    real = np.array([0.012, -0.004], np.float32)  # e.g. a GER mean
    out = relabel_episode(**ep, real_goal=real, strategy="final", tolerance=0.006)
    np.testing.assert_array_equal(out["obs"][:4, OBS_DIM:], np.tile(real, (4, 1)))
    # transition 1 reaches s_2, within 6 mm of the fake goal
    np.testing.assert_array_equal(out["reward"][4:], [0, 1, 0, 1])
    out = relabel_episode(**ep, strategy="final", tolerance=0.004)
    np.testing.assert_array_equal(out["reward"][4:], [0, 0, 0, 1])


def test_successful_episode_untouched_with_only_failed():
    ep = make_episode(5, success=True)
    out = relabel_episode(**ep, strategy="final", only_failed=True)
    assert out["obs"].shape[0] == 5
    np.testing.assert_array_equal(out["reward"], ep["rewards"])
    out = relabel_episode(**ep, strategy="future", only_failed=True, rng=np.random.default_rng(0))
    assert out["obs"].shape[0] == 5
    out = relabel_episode(**ep, strategy="final", only_failed=False)
    assert out["obs"].shape[0] == 10


def test_future_k_goals_per_transition_from_the_future():
    t_len, k = 10, 4
    ep = make_episode(t_len)
    out = relabel_episode(**ep, strategy="future", k=k, rng=np.random.default_rng(1))
    assert out["obs"].shape == (t_len + t_len * k, OBS_DIM + 2)
    fake = slice(t_len, None)
    src = np.repeat(np.arange(t_len), k)  # transition t's k copies are adjacent
    np.testing.assert_array_equal(out["obs"][fake, :OBS_DIM], ep["obs"][src])
    np.testing.assert_array_equal(out["action"][fake], ep["actions"][src])
    goals = out["obs"][fake, OBS_DIM:]
    np.testing.assert_array_equal(goals, out["next_obs"][fake, OBS_DIM:])
    j = np.rint(goals[:, 0] / 0.05).astype(int)  # which state each goal came from
    np.testing.assert_allclose(goals, ep["achieved_goals"][j])
    assert np.all(j >= src + 1) and np.all(j <= t_len)  # from s_{t+1}..s_T
    assert np.any(j == src + 1) and np.any(j == t_len)  # both ends are reachable
    np.testing.assert_array_equal(out["reward"][fake], (j == src + 1).astype(np.float32))
    assert len(np.unique(j[src == 0])) > 1  # k goals, not one repeated


def test_future_is_reproducible_and_uniform_over_future():
    ep = make_episode(3)
    a = relabel_episode(**ep, strategy="future", k=4, rng=np.random.default_rng(2))
    b = relabel_episode(**ep, strategy="future", k=4, rng=np.random.default_rng(2))
    np.testing.assert_array_equal(a["obs"], b["obs"])
    # transition 0 of a 3-step episode: goals from s_1, s_2, s_3 equally often
    rng = np.random.default_rng(3)
    j = np.concatenate(
        [
            np.rint(relabel_episode(**ep, strategy="future", k=50, rng=rng)["obs"][3:53, OBS_DIM] / 0.05)
            for _ in range(60)
        ]
    )
    freq = np.bincount(j.astype(int), minlength=4)[1:] / j.size
    np.testing.assert_allclose(freq, 1 / 3, atol=0.04)


def test_relabelled_output_feeds_the_buffer():
    ep = make_episode(6)
    out = relabel_episode(**ep, strategy="future", k=4, rng=np.random.default_rng(0))
    buf = ReplayBuffer(100, OBS_DIM + 2, (3,), seed=0)
    idx = buf.add_batch(out)
    assert len(idx) == 6 * 5 and len(buf) == 30


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"achieved_goals": np.zeros((5, 2))}, r"achieved_goals must be \(T \+ 1, g\) = \(6, g\)"),
        ({"rewards": np.zeros(4)}, r"rewards has shape \(4,\), expected leading dim 5"),
        ({"next_obs": np.zeros((5, 3))}, r"next_obs has shape \(5, 3\)"),
        ({"real_goal": np.zeros(3)}, r"real_goal has shape \(3,\), expected \(2,\)"),
        ({"strategy": "episode"}, "strategy must be 'final' or 'future'"),
        ({"strategy": "future", "k": 0}, "k must be >= 1"),
    ],
)
def test_bad_input_raises(change, message):
    ep = make_episode(5)
    ep.update(change)
    with pytest.raises(ValueError, match=message):
        relabel_episode(**ep)
