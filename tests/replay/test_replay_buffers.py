"""Tests for the ring buffer and PER: the report's scheme (§4.2) and Schaul et al.'s proportional one."""

import numpy as np
import pytest
from safetensors.numpy import load, save

from kuka_rl.replay import Batch, PrioritizedReplayBuffer, ReplayBuffer

OBS_DIM, ACT_DIM = 3, 2


def make_batch(n: int, start: int = 0, reward=None, extrinsic: bool = False) -> dict[str, np.ndarray]:
    """Transitions whose obs[:, 0] is a running counter, so each stored row can be traced back."""
    k = np.arange(start, start + n, dtype=np.float32)
    batch = {
        "obs": np.stack([k, k + 0.5, -k], axis=1),
        "action": np.stack([k, -k], axis=1) / 100.0,
        "reward": np.zeros(n, np.float32) if reward is None else np.asarray(reward, np.float32),
        "next_obs": np.stack([k + 1, k + 1.5, -k - 1], axis=1),
        "done": (k % 5 == 4).astype(np.float32),
        "object_id": (k % 9).astype(np.int64),
    }
    if extrinsic:
        batch["extrinsic"] = (k % 3) / 3.0
    return batch


def counters(buf: ReplayBuffer) -> np.ndarray:
    return buf.as_dict()["obs"][:, 0]


# ----------------------------------------------------------------------------------------- ring buffer
def test_add_and_sample_shapes_and_dtypes():
    buf = ReplayBuffer(10, OBS_DIM, (ACT_DIM,), np.float32, seed=0)
    idx = buf.add_batch(make_batch(4))
    np.testing.assert_array_equal(idx, [0, 1, 2, 3])
    assert len(buf) == 4
    b = buf.sample(16)
    assert isinstance(b, Batch) and len(b) == 16
    assert b.obs.shape == (16, OBS_DIM) and b.obs.dtype == np.float32
    assert b.action.shape == (16, ACT_DIM) and b.action.dtype == np.float32
    assert b.reward.shape == b.done.shape == b.weights.shape == (16,)
    assert b.object_id.dtype == np.int64 and b.extrinsic is None
    np.testing.assert_array_equal(b.weights, 1.0)
    assert b.indices.max() < 4
    np.testing.assert_array_equal(b.obs[:, 0], b.indices)  # rows travel together


def test_discrete_actions_and_default_object_id():
    buf = ReplayBuffer(5, OBS_DIM, (), np.int64, seed=0)
    batch = make_batch(3)
    del batch["object_id"]
    batch["action"] = np.array([0, 6, 2])
    buf.add_batch(batch)
    b = buf.sample(8)
    assert b.action.shape == (8,) and b.action.dtype == np.int64
    np.testing.assert_array_equal(b.object_id, -1)
    batch["action"] = np.array([0.0, 1.5, 2.0])
    with pytest.raises(ValueError, match="'action' has dtype float64, cannot store as int64"):
        buf.add_batch(batch)


def test_ring_overwrite():
    buf = ReplayBuffer(5, OBS_DIM, (ACT_DIM,), seed=0)
    buf.add_batch(make_batch(3, start=0))
    idx = buf.add_batch(make_batch(4, start=3))
    np.testing.assert_array_equal(idx, [3, 4, 0, 1])
    assert len(buf) == 5
    np.testing.assert_array_equal(counters(buf), [5, 6, 2, 3, 4])
    # a batch larger than the buffer keeps its last `capacity` rows
    idx = buf.add_batch(make_batch(12, start=100))
    assert len(buf) == 5 and len(idx) == 5
    np.testing.assert_array_equal(np.sort(counters(buf)), np.arange(107, 112))
    np.testing.assert_array_equal(idx, [4, 0, 1, 2, 3])  # as if added one by one from slot 2
    np.testing.assert_array_equal(counters(buf)[idx], np.arange(107, 112))


def test_extrinsic_stored_and_rewritable():
    buf = ReplayBuffer(6, OBS_DIM, (ACT_DIM,), seed=0, store_extrinsic=True)
    buf.add_batch(make_batch(6, extrinsic=True))
    b = buf.sample(4)
    np.testing.assert_allclose(b.extrinsic, (b.indices % 3) / 3.0)
    buf.set_extrinsic(np.array([0, 1]), np.array([0.9, 0.8]))
    np.testing.assert_allclose(buf.as_dict()["extrinsic"][:2], [0.9, 0.8])
    with pytest.raises(ValueError, match="'extrinsic' is missing"):
        buf.add_batch(make_batch(1))
    with pytest.raises(ValueError, match="store_extrinsic=False"):
        ReplayBuffer(6, OBS_DIM, (ACT_DIM,)).add_batch(make_batch(1, extrinsic=True))


def test_as_dict_is_read_only_view():
    buf = ReplayBuffer(6, OBS_DIM, (ACT_DIM,), seed=0)
    buf.add_batch(make_batch(2))
    view = buf.as_dict()
    assert view["obs"].shape == (2, OBS_DIM)
    with pytest.raises(ValueError):
        view["reward"][0] = 1.0


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda b: b.update(obs=b["obs"][:, :2]), r"'obs' has shape \(4, 2\), expected \(4, 3\)"),
        (lambda b: b.update(action=b["action"][:3]), r"'action' has shape \(3, 2\), expected \(4, 2\)"),
        (lambda b: b.pop("done"), r"missing keys \['done'\]"),
        (lambda b: b.update(goal=np.zeros(4)), r"unknown keys \['goal'\]"),
        (lambda b: b["reward"].__setitem__(1, np.nan), "'reward' contains NaN or inf"),
        (lambda b: b.update(reward=np.float32(1.0)), "'reward' must be 1-D"),
    ],
)
def test_bad_batch_raises(mutate, message):
    buf = ReplayBuffer(10, OBS_DIM, (ACT_DIM,), seed=0)
    batch = make_batch(4)
    mutate(batch)
    with pytest.raises(ValueError, match=message):
        buf.add_batch(batch)
    assert len(buf) == 0


def test_sample_from_empty_raises():
    for buf in (ReplayBuffer(4, OBS_DIM, (ACT_DIM,)), PrioritizedReplayBuffer(4, OBS_DIM, (ACT_DIM,))):
        with pytest.raises(ValueError, match="cannot sample from an empty replay buffer"):
            buf.sample(2)


def round_trip(buf: ReplayBuffer, fresh: ReplayBuffer) -> None:
    """Save through safetensors (numpy arrays only) and load into ``fresh``."""
    state = buf.state_dict()
    assert all(isinstance(v, np.ndarray) for v in state.values())
    fresh.load_state_dict(load(save(state)))
    for key, value in buf.state_dict().items():
        np.testing.assert_array_equal(fresh.state_dict()[key], value, err_msg=key)
        assert fresh.state_dict()[key].dtype == value.dtype


def assert_same_batches(a: ReplayBuffer, b: ReplayBuffer, calls: int = 3) -> None:
    for _ in range(calls):
        x, y = a.sample(32), b.sample(32)
        for field in ("obs", "action", "reward", "next_obs", "done", "object_id", "indices", "weights"):
            np.testing.assert_array_equal(getattr(x, field), getattr(y, field), err_msg=field)


def test_state_dict_round_trip_exact_uniform():
    buf = ReplayBuffer(8, OBS_DIM, (ACT_DIM,), seed=5, store_extrinsic=True)
    buf.add_batch(make_batch(11, extrinsic=True))  # wrapped
    buf.sample(4)
    fresh = ReplayBuffer(8, OBS_DIM, (ACT_DIM,), seed=99, store_extrinsic=True)
    round_trip(buf, fresh)
    assert len(fresh) == 8
    assert_same_batches(buf, fresh)
    # the write pointer survived: the next add lands in the same slot
    np.testing.assert_array_equal(buf.add_batch(make_batch(1, extrinsic=True)), [3])
    np.testing.assert_array_equal(fresh.add_batch(make_batch(1, extrinsic=True)), [3])


def test_a_buffer_grows_before_it_is_full_exactly_and_not_after():
    small, straight = (ReplayBuffer(c, OBS_DIM, (ACT_DIM,), seed=5) for c in (8, 16))
    for buf in (small, straight):
        buf.add_batch(make_batch(5))
        buf.sample(3)
    grown = ReplayBuffer(16, OBS_DIM, (ACT_DIM,), seed=99)
    grown.load_state_dict(small.state_dict())  # 5 of 8, in insertion order: nothing lost, nothing reordered
    for buf in (grown, straight):
        buf.add_batch(make_batch(7, start=5))  # past the old capacity, nothing overwritten
    assert len(grown) == 12 and list(counters(grown)) == list(range(12))
    assert_same_batches(grown, straight)
    small.add_batch(make_batch(6, start=5))  # 8 of 8, wrapped: its oldest rows are gone
    with pytest.raises(ValueError, match="capacity 8 != buffer's 16 .*only before it is full; this one holds 8 of 8"):
        ReplayBuffer(16, OBS_DIM, (ACT_DIM,)).load_state_dict(small.state_dict())


def test_load_state_dict_rejects_mismatch():
    buf = ReplayBuffer(16, OBS_DIM, (ACT_DIM,), seed=5)
    buf.add_batch(make_batch(3))
    with pytest.raises(ValueError, match="capacity 16 != buffer's 8"):  # never shrinks
        ReplayBuffer(8, OBS_DIM, (ACT_DIM,)).load_state_dict(buf.state_dict())
    buf = ReplayBuffer(8, OBS_DIM, (ACT_DIM,), seed=5)
    buf.add_batch(make_batch(3))
    with pytest.raises(ValueError, match=r"'obs' is \(3, 3\) float32, expected \(3, 4\) float32"):
        ReplayBuffer(8, 4, (ACT_DIM,)).load_state_dict(buf.state_dict())
    with pytest.raises(ValueError, match=r"missing \['max_priority', 'num_samples', 'priority'\]"):
        PrioritizedReplayBuffer(8, OBS_DIM, (ACT_DIM,)).load_state_dict(buf.state_dict())


# -------------------------------------------------------------------------------------- PER, "report"
def brute_force_p(pr: np.ndarray, alpha: float) -> np.ndarray:
    return pr**alpha / np.sum(pr**alpha)


def test_report_defaults():
    buf = PrioritizedReplayBuffer(10, OBS_DIM, (ACT_DIM,))
    assert (buf.alpha, buf.epsilon, buf.error_bound) == (0.4, 0.01, 1.0)
    schaul = PrioritizedReplayBuffer(10, OBS_DIM, (ACT_DIM,), scheme="schaul")
    assert (schaul.alpha, schaul.beta0, schaul.error_bound) == (0.6, 0.4, np.inf)


def test_report_burn_in_priority_is_reward_and_new_is_one():
    buf = PrioritizedReplayBuffer(20, OBS_DIM, (ACT_DIM,), seed=0)
    rewards = np.array([1, 0, 1, 0, 0, 1], np.float32)
    buf.add_batch(make_batch(6, reward=rewards), burn_in=True)
    # burn-in failures (reward 0) are floored at epsilon: sampled rarely, not never
    np.testing.assert_allclose(buf.priorities, [1, 0.01, 1, 0.01, 0.01, 1])
    buf.add_batch(make_batch(3, start=6, reward=np.ones(3)))  # training-time transitions
    np.testing.assert_allclose(buf.priorities[6:], 1.0)
    buf.add_batch(make_batch(2, start=9, reward=np.zeros(2)), priority=np.array([0.0, 0.5]))
    np.testing.assert_allclose(buf.priorities[9:], [0.01, 0.5])
    np.testing.assert_allclose(buf.probabilities(), brute_force_p(buf.priorities, 0.4))
    np.testing.assert_array_equal(buf.sample(8).weights, 1.0)  # the report uses no IS weights
    with pytest.raises(ValueError, match="not both"):
        buf.add_batch(make_batch(1), priority=np.ones(1), burn_in=True)


def test_burn_in_with_extrinsic_uses_total_reward_clipped_to_bound():
    buf = PrioritizedReplayBuffer(10, OBS_DIM, (ACT_DIM,), store_extrinsic=True, error_bound=2.0)
    batch = make_batch(3, reward=[1.0, 0.0, 1.0], extrinsic=True)  # extrinsic = 0, 1/3, 2/3
    buf.add_batch(batch, burn_in=True)
    np.testing.assert_allclose(buf.priorities, [1.0, 1 / 3, 5 / 3], rtol=1e-6)


@pytest.mark.parametrize("bound", [1.0, 2.0])
def test_report_update_formula(bound):
    buf = PrioritizedReplayBuffer(8, OBS_DIM, (ACT_DIM,), seed=0, error_bound=bound)
    buf.add_batch(make_batch(8))
    td = np.array([-3.0, 0.5, 0.0, 0.995, -1.5, 1e-4, 2.5, -0.2])
    buf.update_priorities(np.arange(8), td)
    expected = np.minimum(np.abs(td) + 0.01, bound)
    np.testing.assert_allclose(buf.priorities, expected)
    np.testing.assert_allclose(buf.probabilities(), brute_force_p(expected, 0.4))
    np.testing.assert_allclose(buf.tree.total, np.sum(expected**0.4))


def test_report_sampling_frequencies_match_p():
    buf = PrioritizedReplayBuffer(12, OBS_DIM, (ACT_DIM,), seed=1)
    rewards = np.array([1, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 1], np.float32)
    buf.add_batch(make_batch(12, reward=rewards), burn_in=True)
    buf.update_priorities(np.array([2, 3]), np.array([0.3, -0.6]))
    p = brute_force_p(buf.priorities, 0.4)
    draws = np.concatenate([buf.sample(100).indices for _ in range(2000)])  # 200k draws
    freq = np.bincount(draws, minlength=12) / draws.size
    np.testing.assert_allclose(freq, p, atol=0.004)
    assert np.abs(p - 1 / 12).max() > 0.04  # uniform sampling would fail the check above
    assert freq[1] > 0  # a reward-0 burn-in transition is still replayed


def test_report_ring_overwrite_resets_priority():
    buf = PrioritizedReplayBuffer(4, OBS_DIM, (ACT_DIM,), seed=0)
    buf.add_batch(make_batch(4, reward=[0, 0, 1, 0]), burn_in=True)
    idx = buf.add_batch(make_batch(2, start=4))
    np.testing.assert_array_equal(idx, [0, 1])
    np.testing.assert_allclose(buf.priorities, [1.0, 1.0, 1.0, 0.01])
    np.testing.assert_allclose(buf.tree.leaves, buf.priorities**0.4)


def test_per_bad_input_raises():
    buf = PrioritizedReplayBuffer(8, OBS_DIM, (ACT_DIM,))
    buf.add_batch(make_batch(4))
    with pytest.raises(ValueError, match="TD errors contain NaN or inf"):
        buf.update_priorities(np.array([0, 1]), np.array([0.1, np.nan]))
    with pytest.raises(ValueError, match="2 indices but 3 TD errors"):
        buf.update_priorities(np.array([0, 1]), np.zeros(3))
    with pytest.raises(ValueError, match=r"indices must lie in \[0, 4\)"):
        buf.update_priorities(np.array([5]), np.zeros(1))
    with pytest.raises(ValueError, match="priority must be finite"):
        buf.add_batch(make_batch(2), priority=np.array([1.0, np.nan]))
    with pytest.raises(ValueError, match=r"priority has shape \(3,\), expected \(2,\)"):
        buf.add_batch(make_batch(2), priority=np.ones(3))
    with pytest.raises(ValueError, match="scheme must be"):
        PrioritizedReplayBuffer(8, OBS_DIM, (ACT_DIM,), scheme="rank")
    with pytest.raises(ValueError, match="epsilon must be > 0"):
        PrioritizedReplayBuffer(8, OBS_DIM, (ACT_DIM,), epsilon=0.0)
    np.testing.assert_allclose(buf.priorities, 1.0)  # nothing was half-applied


# -------------------------------------------------------------------------------------- PER, "schaul"
def test_schaul_new_transitions_get_max_priority_seen():
    buf = PrioritizedReplayBuffer(10, OBS_DIM, (ACT_DIM,), scheme="schaul", seed=0)
    buf.add_batch(make_batch(4))
    np.testing.assert_allclose(buf.priorities, 1.0)
    buf.update_priorities(np.arange(4), np.array([5.0, 0.2, -3.0, 0.0]))
    np.testing.assert_allclose(buf.priorities, [5.01, 0.21, 3.01, 0.01])  # no bound by default
    buf.add_batch(make_batch(2, start=4))
    np.testing.assert_allclose(buf.priorities[4:], 5.01)
    buf.update_priorities(np.array([0, 4, 5]), np.zeros(3))  # the max is "seen so far", not current
    buf.add_batch(make_batch(1, start=6))
    np.testing.assert_allclose(buf.priorities[6], 5.01)
    bounded = PrioritizedReplayBuffer(4, OBS_DIM, (ACT_DIM,), scheme="schaul", error_bound=2.0)
    bounded.add_batch(make_batch(1))
    bounded.update_priorities(np.array([0]), np.array([5.0]))
    np.testing.assert_allclose(bounded.priorities, [2.0])


def schaul_weights(pr: np.ndarray, idx: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    p = brute_force_p(pr, alpha)
    w_all = (len(pr) * p) ** -beta
    return (len(pr) * p[idx]) ** -beta / w_all.max()


def test_schaul_importance_weights_and_beta_annealing():
    buf = PrioritizedReplayBuffer(16, OBS_DIM, (ACT_DIM,), scheme="schaul", beta_steps=10, seed=3)
    buf.add_batch(make_batch(12))
    rng = np.random.default_rng(0)
    buf.update_priorities(np.arange(12), rng.normal(size=12))
    betas = []
    for call in range(13):
        beta = buf.beta
        np.testing.assert_allclose(beta, 0.4 + 0.6 * min(1.0, call / 10))
        b = buf.sample(64)
        np.testing.assert_allclose(b.weights, schaul_weights(buf.priorities, b.indices, 0.6, beta), rtol=1e-5)
        assert b.weights.dtype == np.float32 and b.weights.max() <= 1.0
        betas.append(beta)
    assert betas[0] == 0.4 and betas[10] == 1.0 and betas[12] == 1.0
    assert np.all(np.diff(betas) >= 0)


def test_schaul_sampling_is_stratified():
    buf = PrioritizedReplayBuffer(8, OBS_DIM, (ACT_DIM,), scheme="schaul", seed=0)
    buf.add_batch(make_batch(8))
    # equal priorities and batch 8 = one draw per segment = every slot exactly once
    np.testing.assert_array_equal(np.sort(buf.sample(8).indices), np.arange(8))


@pytest.mark.parametrize("scheme", ["report", "schaul"])
def test_per_state_dict_round_trip_exact(scheme):
    kwargs = {"scheme": scheme, "beta_steps": 50}
    buf = PrioritizedReplayBuffer(8, OBS_DIM, (ACT_DIM,), seed=7, **kwargs)
    buf.add_batch(make_batch(5, reward=[1, 0, 0, 1, 0]), burn_in=True)
    b = buf.sample(6)
    buf.update_priorities(b.indices, np.linspace(-2, 2, 6))
    buf.add_batch(make_batch(5, start=5))  # wraps
    buf.sample(3)
    fresh = PrioritizedReplayBuffer(8, OBS_DIM, (ACT_DIM,), seed=0, **kwargs)
    round_trip(buf, fresh)
    np.testing.assert_array_equal(fresh.priorities, buf.priorities)
    np.testing.assert_array_equal(fresh.tree._sum, buf.tree._sum)
    assert fresh.max_priority == buf.max_priority and fresh.beta == buf.beta
    assert_same_batches(buf, fresh)
