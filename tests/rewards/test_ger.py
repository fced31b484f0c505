"""Tests for the Gaussian Extrinsic Reward (report §4.5, §7; Ng et al. 1999)."""

import json

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from kuka_rl.rewards import (
    DEFAULT_MAX_CORR,
    DEFAULT_MIN_SIGMA,
    GaussianExtrinsicReward,
    GaussianParams,
    error_bound,
    fit_gaussian,
    gaussian_reward,
    regularise_correlation,
)
from kuka_rl.rewards.ger import _mahalanobis_sq


def correlated_points(rng: np.random.Generator, n: int, d: int) -> np.ndarray:
    """Relative positions at a cm scale with real but not near-singular correlations (like grasp states).

    Axes of 1-3 cm spread in a random rotation: correlated, yet far from the |rho| clip and the sigma floor.
    """
    q, _ = np.linalg.qr(rng.normal(size=(d, d)))
    a = q * rng.uniform(0.01, 0.03, size=d)
    return rng.normal(size=(n, d)) @ a.T + rng.normal(size=d) * 0.05


# ----------------------------------------------------------------------------- fit


@pytest.mark.parametrize("d", [2, 3])
def test_fit_matches_numpy_sample_statistics(d):
    rng = np.random.default_rng(d)
    pts = correlated_points(rng, 200, d)
    p = fit_gaussian(pts)
    assert p.dim == d and p.n == 200
    np.testing.assert_allclose(p.mu, pts.mean(axis=0), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(p.sigma, pts.std(axis=0, ddof=1), rtol=1e-12)
    np.testing.assert_allclose(p.corr, np.corrcoef(pts, rowvar=False), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(p.cov, np.cov(pts, rowvar=False, ddof=1), rtol=1e-10, atol=1e-15)
    if d == 2:
        assert p.rho == pytest.approx(np.corrcoef(pts[:, 0], pts[:, 1])[0, 1], rel=1e-10)


# ----------------------------------------------------------------------------- value


@pytest.mark.parametrize("d", [2, 3])
def test_value_is_scipy_pdf_over_pdf_at_mean(d):
    rng = np.random.default_rng(10 + d)
    pts = correlated_points(rng, 100, d)
    p = fit_gaussian(pts)
    mvn = multivariate_normal(mean=pts.mean(axis=0), cov=np.cov(pts, rowvar=False, ddof=1))
    x = p.mu + rng.normal(size=(500, d)) * p.sigma * 2.0
    expected = mvn.pdf(x) / mvn.pdf(p.mu)
    np.testing.assert_allclose(gaussian_reward(p, x), expected, rtol=1e-9, atol=1e-300)


def test_2d_value_is_the_report_formula_and_the_general_form():
    rng = np.random.default_rng(3)
    p = GaussianParams(mu=[0.01, -0.02], sigma=[0.015, 0.03], corr=[[1.0, -0.6], [-0.6, 1.0]], n=7)
    x = rng.normal(size=(300, 2)) * 0.03
    (mx, my), (sx, sy), rho = p.mu, p.sigma, p.rho
    dx, dy = x[:, 0] - mx, x[:, 1] - my
    report = np.exp(
        -1.0 / (2.0 * (1.0 - rho**2)) * (dx**2 / sx**2 + dy**2 / sy**2 - 2.0 * rho * dx * dy / (sx * sy))
    )
    np.testing.assert_allclose(gaussian_reward(p, x), report, rtol=1e-12)
    general = np.exp(-0.5 * _mahalanobis_sq(p, (x - p.mu) / p.sigma))
    np.testing.assert_allclose(general, report, rtol=1e-12)


@pytest.mark.parametrize("d", [2, 3])
def test_value_is_one_at_mean_and_in_unit_interval(d):
    rng = np.random.default_rng(20 + d)
    p = fit_gaussian(correlated_points(rng, 50, d))
    assert gaussian_reward(p, p.mu) == pytest.approx(1.0, abs=1e-15)
    assert np.shape(gaussian_reward(p, p.mu)) == ()
    x = p.mu + rng.normal(size=(2000, d)) * p.sigma * rng.choice([0.1, 1.0, 10.0, 1e3], size=(2000, 1))
    r = gaussian_reward(p, x)
    assert r.shape == (2000,)
    assert np.all((r >= 0.0) & (r <= 1.0))
    assert r.min() == 0.0  # far points underflow to exactly 0, not NaN


# ----------------------------------------------------------------------------- degenerate inputs


def test_all_points_equal_floors_sigma_and_zeroes_correlation():
    pts = np.tile([0.1, -0.3], (6, 1))
    p = fit_gaussian(pts)
    np.testing.assert_allclose(p.mu, [0.1, -0.3])
    np.testing.assert_array_equal(p.sigma, [DEFAULT_MIN_SIGMA, DEFAULT_MIN_SIGMA])
    np.testing.assert_array_equal(p.corr, np.eye(2))
    assert gaussian_reward(p, p.mu) == pytest.approx(1.0)
    # one step of the floor away: exp(-0.5)
    assert gaussian_reward(p, p.mu + [DEFAULT_MIN_SIGMA, 0.0]) == pytest.approx(np.exp(-0.5))


def test_floor_is_configurable_and_one_flat_axis_gets_no_correlation():
    rng = np.random.default_rng(4)
    pts = np.column_stack([rng.normal(size=20) * 0.02, np.full(20, 0.05), rng.normal(size=20) * 0.03])
    p = fit_gaussian(pts, min_sigma=0.005)
    assert p.sigma[1] == 0.005
    np.testing.assert_allclose(p.sigma[[0, 2]], pts[:, [0, 2]].std(axis=0, ddof=1))
    assert p.corr[0, 1] == p.corr[1, 2] == 0.0
    assert p.corr[0, 2] == pytest.approx(np.corrcoef(pts[:, 0], pts[:, 2])[0, 1])


def test_collinear_points_clip_rho():
    t = np.linspace(-0.02, 0.02, 10)
    p = fit_gaussian(np.column_stack([t, 2 * t + 0.01]))
    assert p.rho == DEFAULT_MAX_CORR
    p = fit_gaussian(np.column_stack([t, -t]), max_corr=0.9)
    assert p.rho == -0.9
    assert np.isfinite(gaussian_reward(p, np.array([[0.05, 0.05]]))).all()


def test_3d_inconsistent_clipped_correlations_stay_positive_definite():
    bad = np.array([[1.0, 0.999, -0.999], [0.999, 1.0, 0.999], [-0.999, 0.999, 1.0]])
    r = regularise_correlation(bad, 0.99)
    assert np.linalg.eigvalsh(r)[0] >= 0.01 - 1e-12
    np.testing.assert_allclose(np.diag(r), 1.0)
    assert np.all(np.abs(r[np.triu_indices(3, 1)]) <= 0.99)
    GaussianParams(mu=np.zeros(3), sigma=np.ones(3), corr=r, n=3)  # validates


@pytest.mark.parametrize("n", [0, 1])
def test_fewer_than_two_points_raises(n):
    with pytest.raises(ValueError, match="at least 2"):
        fit_gaussian(np.zeros((n, 2)))


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_nan_inputs_raise(bad):
    pts = np.zeros((5, 2))
    pts[2, 1] = bad
    with pytest.raises(ValueError, match="NaN"):
        fit_gaussian(pts)
    p = fit_gaussian(np.random.default_rng(0).normal(size=(5, 2)))
    with pytest.raises(ValueError, match="NaN"):
        gaussian_reward(p, pts)
    ger = GaussianExtrinsicReward()
    with pytest.raises(ValueError, match="NaN"):
        ger.extrinsic(np.zeros(5, int), pts)
    with pytest.raises(ValueError, match="NaN"):
        ger.shaped_reward(np.full(5, np.nan), 0, None, np.zeros((5, 2)), 0.99, False)


def test_wrong_dims_raise():
    with pytest.raises(ValueError, match="dimension must be 2"):
        fit_gaussian(np.zeros((5, 4)))
    with pytest.raises(ValueError, match="dimension must be 2"):
        GaussianExtrinsicReward(dim=1)
    p = fit_gaussian(np.random.default_rng(0).normal(size=(5, 2)))
    with pytest.raises(ValueError, match="2 columns"):
        gaussian_reward(p, np.zeros((3, 3)))
    ger = GaussianExtrinsicReward(dim=3)
    with pytest.raises(ValueError, match="3 columns"):
        ger.fit([0, 0], np.zeros((2, 2)), [True, True])
    with pytest.raises(ValueError, match="shape"):
        ger.extrinsic([0, 1, 2], np.zeros((2, 3)))
    with pytest.raises(ValueError, match="shape"):
        ger.extrinsic(0, np.zeros((2, 3, 1)))
    with pytest.raises(ValueError, match="integers"):
        ger.extrinsic([0.5, 1.0], np.zeros((2, 3)))


def test_params_validation_and_from_dict_with_rho():
    with pytest.raises(ValueError, match="positive"):
        GaussianParams(mu=[0, 0], sigma=[0.0, 1.0], corr=np.eye(2), n=2)
    with pytest.raises(ValueError, match="positive definite"):
        GaussianParams(mu=[0, 0], sigma=[1.0, 1.0], corr=[[1, 1], [1, 1]], n=2)
    with pytest.raises(ValueError, match="shape"):
        GaussianParams(mu=[0, 0], sigma=[1.0, 1.0, 1.0], corr=np.eye(2), n=2)
    p = GaussianParams.from_dict({"mu": [0.0, 0.1], "sigma": [0.01, 0.02], "rho": 0.3, "n": 9})
    assert p.rho == 0.3 and p.n == 9
    with pytest.raises(ValueError, match="missing"):
        GaussianParams.from_dict({"mu": [0.0, 0.1], "n": 9})


# ----------------------------------------------------------------------------- per-object + pooled


def make_dataset(rng: np.random.Generator, d: int = 2):
    """Object 1: 40 successes around (0.02, -0.01); object 2: 3 successes; failures everywhere."""
    ids, pos, succ = [], [], []
    for obj, n_succ, centre in ((1, 40, [0.02, -0.01, 0.0]), (2, 3, [-0.03, 0.02, 0.01])):
        ids += [obj] * n_succ
        pos.append(np.asarray(centre[:d]) + rng.normal(size=(n_succ, d)) * 0.01)
        succ += [True] * n_succ
    ids += [1] * 30 + [2] * 30 + [3] * 30
    pos.append(rng.normal(size=(90, d)) * 0.5)
    succ += [False] * 90
    return np.array(ids), np.concatenate(pos), np.array(succ)


@pytest.mark.parametrize("d", [2, 3])
def test_per_object_fit_and_pooled_fallback(d):
    rng = np.random.default_rng(5)
    ids, pos, succ = make_dataset(rng, d)
    ger = GaussianExtrinsicReward(dim=d, min_successes=5)
    ger.fit(ids, pos, succ)
    assert set(ger.params) == {1}
    assert ger.counts == {1: 40, 2: 3}
    assert ger.params[1] == fit_gaussian(pos[(ids == 1) & succ])  # failures are not fitted
    assert ger.pooled == fit_gaussian(pos[succ])
    x = rng.normal(size=(10, d)) * 0.02
    np.testing.assert_array_equal(ger.extrinsic(1, x), gaussian_reward(ger.params[1], x))
    np.testing.assert_array_equal(ger.extrinsic(2, x), gaussian_reward(ger.pooled, x))
    np.testing.assert_array_equal(ger.extrinsic(7, x), gaussian_reward(ger.pooled, x))  # never seen
    mixed = ger.extrinsic(np.array([1, 2] * 5), x)
    np.testing.assert_array_equal(mixed[0::2], gaussian_reward(ger.params[1], x[0::2]))
    np.testing.assert_array_equal(mixed[1::2], gaussian_reward(ger.pooled, x[1::2]))


def test_no_fit_gives_zero_and_refit_replaces():
    ger = GaussianExtrinsicReward()
    np.testing.assert_array_equal(ger.extrinsic([0, 1], np.zeros((2, 2))), [0.0, 0.0])
    ger.fit([4], [[0.0, 0.0]], [True])  # one success: no pooled fit possible
    assert ger.pooled is None and ger.counts == {4: 1}
    np.testing.assert_array_equal(ger.extrinsic(4, np.zeros((1, 2))), [0.0])
    rng = np.random.default_rng(6)
    ids, pos, succ = make_dataset(rng)
    ger.fit(ids, pos, succ)
    ger.fit(ids, pos, np.zeros_like(succ))  # refit on no successes wipes the fit
    assert ger.params == {} and ger.pooled is None and ger.counts == {}


def test_refit_due_counts_from_the_last_fit():
    rng = np.random.default_rng(7)
    ids, pos, succ = make_dataset(rng)
    ger = GaussianExtrinsicReward(mode="from_scratch", refit_every=50)
    assert ger.refit_due(0)
    ger.fit_from_transitions(ids, pos, succ.astype(float), episode=100)
    assert not ger.refit_due(149) and ger.refit_due(150)
    assert not GaussianExtrinsicReward(mode="prior").refit_due(10**6)


# ----------------------------------------------------------------------------- shaping modes


@pytest.mark.parametrize("mode", ["prior", "from_scratch"])
def test_additive_mode_is_r_plus_rg_of_next_state(mode):
    rng = np.random.default_rng(8)
    ids, pos, succ = make_dataset(rng)
    ger = GaussianExtrinsicReward(mode=mode)
    ger.fit(ids, pos, succ)
    n = 500
    obj = rng.choice([1, 2, 3], size=n)
    s, s2 = rng.normal(size=(n, 2)) * 0.03, rng.normal(size=(n, 2)) * 0.03
    r = rng.choice([0.0, 1.0], size=n)
    out = ger.shaped_reward(r, obj, s, s2, 0.99, rng.random(n) < 0.1)
    np.testing.assert_array_equal(out, r + ger.extrinsic(obj, s2))
    assert np.all((out >= 0.0) & (out <= 2.0)) and out.max() > 1.0
    np.testing.assert_array_equal(ger.shaped_reward(r, obj, None, s2, 0.99, False), out)
    assert error_bound(ger.mode) == 2.0


@pytest.mark.parametrize("d", [2, 3])
def test_potential_shaping_telescopes_over_an_episode(d):
    rng = np.random.default_rng(9 + d)
    ids, pos, succ = make_dataset(rng, d)
    ger = GaussianExtrinsicReward(dim=d, mode="potential")
    ger.fit(ids, pos, succ)
    gamma, T = 0.97, 25
    traj = ger.params[1].mu + np.cumsum(rng.normal(size=(T + 1, d)) * 0.005, axis=0)  # s_0 .. s_T
    r = np.zeros(T)
    r[-1] = 1.0
    dones = np.zeros(T, bool)
    dones[-1] = True
    discount = gamma ** np.arange(T)
    new = ger.shaped_reward(r, 1, traj[:-1], traj[1:], gamma, dones)
    phi0 = ger.extrinsic(1, traj[:1])[0]
    assert phi0 > 0.01
    # sum_t gamma^t F_t = -Phi(s_0) with Phi(terminal) = 0 (Ng et al. 1999)
    assert np.sum(discount * (new - r)) == pytest.approx(-phi0, abs=1e-12)
    assert np.sum(discount * new) == pytest.approx(np.sum(discount * r) - phi0, abs=1e-12)
    # without a terminal flag (truncation) it telescopes to gamma^T Phi(s_T) - Phi(s_0)
    trunc = ger.shaped_reward(r, 1, traj[:-1], traj[1:], gamma, False)
    phiT = ger.extrinsic(1, traj[-1:])[0]
    assert np.sum(discount * (trunc - r)) == pytest.approx(gamma**T * phiT - phi0, abs=1e-12)
    assert error_bound(ger.mode) == 1.0


def test_potential_mode_needs_current_state_and_valid_gamma():
    ger = GaussianExtrinsicReward(mode="potential")
    with pytest.raises(ValueError, match="rel_positions"):
        ger.shaped_reward([0.0], 0, None, np.zeros((1, 2)), 0.99, [False])
    with pytest.raises(ValueError, match="gamma"):
        ger.shaped_reward([0.0], 0, np.zeros((1, 2)), np.zeros((1, 2)), 1.5, [False])
    with pytest.raises(ValueError, match="rows"):
        ger.shaped_reward([0.0], 0, np.zeros((2, 2)), np.zeros((1, 2)), 0.9, [False])
    with pytest.raises(ValueError, match="mode"):
        GaussianExtrinsicReward(mode="additive")


def test_error_bound_helper():
    assert error_bound("prior") == error_bound("from_scratch") == 2.0
    assert error_bound("potential") == error_bound(None) == 1.0
    with pytest.raises(ValueError):
        error_bound("bogus")


# ----------------------------------------------------------------------------- persistence


@pytest.mark.parametrize("d", [2, 3])
def test_state_dict_json_round_trip_is_exact(d):
    rng = np.random.default_rng(11 + d)
    ids, pos, succ = make_dataset(rng, d)
    ger = GaussianExtrinsicReward(dim=d, mode="from_scratch", min_successes=4, refit_every=7, min_sigma=2e-3)
    ger.fit(ids, pos, succ, episode=42)
    state = ger.state_dict()
    loaded = GaussianExtrinsicReward.from_state_dict(json.loads(json.dumps(state)))
    assert loaded.state_dict() == state
    assert loaded.params == ger.params and loaded.pooled == ger.pooled and loaded.counts == ger.counts
    config = (loaded.dim, loaded.mode, loaded.refit_every, loaded.last_fit_episode)
    assert config == (d, "from_scratch", 7, 42)
    x = rng.normal(size=(50, d)) * 0.03
    obj = rng.choice([1, 2, 3], size=50)
    np.testing.assert_array_equal(loaded.extrinsic(obj, x), ger.extrinsic(obj, x))
    with pytest.raises(ValueError, match="version"):
        loaded.load_state_dict({**state, "version": 99})
    with pytest.raises(ValueError, match="missing"):
        loaded.load_state_dict({k: v for k, v in state.items() if k != "pooled"})


def test_summary_lists_objects_and_fallbacks():
    rng = np.random.default_rng(12)
    ids, pos, succ = make_dataset(rng)
    ger = GaussianExtrinsicReward()
    assert "pooled: none" in ger.summary()
    ger.fit(ids, pos, succ)
    text = ger.summary()
    assert "mode=prior" in text
    assert "object 1: n=40 mu=(x=" in text and "rho=(xy=" in text
    assert "object 2: 3 successes -> pooled fit" in text
    assert "pooled: n=43" in text
