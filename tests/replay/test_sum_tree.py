"""Tests for the sum tree behind proportional PER (Schaul et al. 2015)."""

import numpy as np
import pytest

from kuka_rl.replay import SumTree


def check_internal_nodes(tree: SumTree) -> None:
    """Every internal node equals the sum / min / max of its two children."""
    node = np.arange(1, tree.size)
    np.testing.assert_array_equal(tree._sum[node], tree._sum[2 * node] + tree._sum[2 * node + 1])
    np.testing.assert_array_equal(tree._min[node], np.minimum(tree._min[2 * node], tree._min[2 * node + 1]))
    np.testing.assert_array_equal(tree._max[node], np.maximum(tree._max[2 * node], tree._max[2 * node + 1]))


def test_layout_is_power_of_two():
    assert SumTree(1).size == 1
    assert SumTree(8).size == 8
    tree = SumTree(37)
    assert tree.size == 64 and tree._sum.shape == (128,) and tree._sum.dtype == np.float64
    assert tree.total == 0.0 and tree.min == np.inf and tree.max == -np.inf


def test_update_total_min_max_match_brute_force():
    rng = np.random.default_rng(0)
    tree = SumTree(37)
    ref = np.zeros(37)
    written = np.zeros(37, dtype=bool)
    for _ in range(200):
        idx = rng.integers(0, 37, size=rng.integers(1, 20))  # duplicates on purpose
        pr = rng.uniform(0, 5, size=idx.size)
        tree.update(idx, pr)
        for i, p in zip(idx, pr, strict=True):  # brute force: sequential, last write wins
            ref[i] = p
        written[idx] = True
        np.testing.assert_allclose(tree.total, ref.sum(), rtol=1e-12)
        assert tree.min == ref[written].min() and tree.max == ref[written].max()
    np.testing.assert_array_equal(tree.leaves, ref)
    np.testing.assert_array_equal(tree.get(np.arange(37)), ref)
    check_internal_nodes(tree)


def test_set_all_equals_incremental_updates():
    rng = np.random.default_rng(1)
    pr = rng.uniform(0, 3, size=21)
    a, b = SumTree(21), SumTree(21)
    a.update(np.arange(21), pr)
    b.set_all(pr)
    np.testing.assert_array_equal(a._sum, b._sum)
    np.testing.assert_array_equal(a._min, b._min)
    np.testing.assert_array_equal(a._max, b._max)


def test_find_prefix_sum_matches_brute_force():
    rng = np.random.default_rng(2)
    pr = rng.integers(0, 10, size=50).astype(float)  # integers: tree sums and cumsum agree exactly
    pr[[0, 7, 49]] = 0.0
    tree = SumTree(50)
    tree.update(np.arange(50), pr)
    values = rng.uniform(0, tree.total, size=10_000)
    expected = np.searchsorted(np.cumsum(pr), values, side="right")
    np.testing.assert_array_equal(tree.find_prefix_sum(values), expected)


def test_zero_leaves_never_returned_even_at_total():
    tree = SumTree(6)
    tree.update(np.arange(6), np.array([0.0, 2.0, 0.0, 1.0, 0.0, 0.0]))
    got = tree.find_prefix_sum(np.array([0.0, 1.999, 2.0, tree.total, tree.total * 1.5]))
    np.testing.assert_array_equal(got, [1, 1, 3, 3, 3])


def test_sampling_frequencies_match_priorities():
    rng = np.random.default_rng(3)
    pr = np.array([0.5, 1.0, 2.0, 4.0, 0.0, 8.0, 0.25, 3.0, 1.5, 0.0])
    tree = SumTree(10)
    tree.update(np.arange(10), pr)
    n = 200_000
    counts = np.bincount(tree.find_prefix_sum(rng.uniform(0, tree.total, size=n)), minlength=10)
    p = pr / pr.sum()
    freq = counts / n
    assert counts[pr == 0].sum() == 0
    # binomial sd <= 0.0011 here; 0.005 is > 4 sd, while uniform sampling would be off by ~0.3
    np.testing.assert_allclose(freq, p, atol=0.005)
    assert np.abs(np.full(10, 0.1) - p).max() > 0.05
    # chi-square on the non-zero cells: 7 dof, p = 1e-4 critical value is ~29.9
    nz = pr > 0
    chi2 = ((counts[nz] - n * p[nz]) ** 2 / (n * p[nz])).sum()
    assert chi2 < 29.9


def test_capacity_one():
    tree = SumTree(1)
    tree.update(np.array([0]), np.array([2.5]))
    assert tree.total == 2.5 and tree.min == 2.5
    np.testing.assert_array_equal(tree.find_prefix_sum(np.array([0.0, 2.4])), [0, 0])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, -1e-9])
def test_bad_priority_raises(bad):
    tree = SumTree(4)
    with pytest.raises(ValueError, match="priorities must be"):
        tree.update(np.array([0, 1]), np.array([1.0, bad]))
    assert tree.total == 0.0  # nothing half-written


def test_bad_indices_and_shapes_raise():
    tree = SumTree(4)
    with pytest.raises(ValueError, match=r"indices must lie in \[0, 4\)"):
        tree.update(np.array([4]), np.array([1.0]))
    with pytest.raises(ValueError, match="must be integers"):
        tree.update(np.array([0.5]), np.array([1.0]))
    with pytest.raises(ValueError, match="2 indices but 1 priorities"):
        tree.update(np.array([0, 1]), np.array([1.0]))
    with pytest.raises(ValueError, match="empty"):
        tree.find_prefix_sum(np.array([0.0]))
    with pytest.raises(ValueError, match="capacity must be >= 1"):
        SumTree(0)
