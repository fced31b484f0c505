"""Gaussian Extrinsic Reward (GER): a dense reward from where successful grasps ended.

Report §4.5: for each object, fit a Gaussian to the gripper-to-object relative position
(x, y with the height hack on; x, y, z without it, report §7) at the final state of
successful episodes, and add its *unscaled* density R_g in [0, 1] to the sparse grasp
reward R in {0, 1} at every step, so R_new = R + R_g lies in [0, 2].

Three modes, all sharing one fit:

- ``prior`` (the report's method): fit once from a trained agent's or the burn-in's
  successes; R_new = R + R_g(s').
- ``from_scratch`` (report §7): the same additive reward, refit every ``refit_every``
  episodes from the replay buffer's rewarded transitions; the trainer keeps burning in
  until every object has a success (the training loop decides, not this class).
- ``potential`` (Ng, Harada & Russell 1999): R_new = R + F with
  F = gamma * Phi(s') - Phi(s), Phi = R_g and Phi(terminal) = 0. Over an episode the
  shaping telescopes to -Phi(s_0), which does not depend on the policy, so the optimal
  policy is unchanged. (Report §7 writes gamma * R_g(s) - R_g(s'); that has the roles of
  s and s' swapped and is not the policy-invariant form.)

State convention: a transition (s, a, R, s') is credited with R_g(s'), the state the
action reached. That matches the report's "(0, 2] for terminal states": the grasp reward
and the final-state R_g land on the same (last) transition, and an action is rewarded
for moving the gripper towards the success spot rather than for where it started.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

SUPPORTED_DIMS = (2, 3)
"""2: relative (x, y), height hack on (report §4.5); 3: (x, y, z), height hack off (report §7)."""

DEFAULT_MIN_SIGMA = 1e-3
"""Lower bound on each fitted standard deviation, in metres: keeps R_g finite and not a spike."""

DEFAULT_MAX_CORR = 0.99
"""Upper bound on |correlation|: the 2-D formula divides by 1 - rho^2."""

DEFAULT_MIN_SUCCESSES = 5
"""Objects with fewer successes than this use the pooled (all-objects) fit."""

DEFAULT_REFIT_EVERY = 100
"""``from_scratch`` mode: episodes between refits (the report's N, report §7)."""

ADDITIVE_MODES = ("prior", "from_scratch")
MODES = (*ADDITIVE_MODES, "potential")

_STATE_VERSION = 1


# --------------------------------------------------------------------------- validation


def _check_dim(d: int) -> int:
    if d not in SUPPORTED_DIMS:
        raise ValueError(
            "GER dimension must be 2 (relative x, y; height hack on) or 3 (x, y, z; height hack off), "
            f"got {d}"
        )
    return d


def _as_points(points: Any, dim: int | None, name: str) -> np.ndarray:
    """Return ``points`` as a finite float (n, d) array; a single (d,) point becomes (1, d)."""
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2:
        raise ValueError(f"{name} must have shape (n, d) or (d,), got shape {np.shape(points)}")
    if dim is None:
        _check_dim(arr.shape[1])
    elif arr.shape[1] != dim:
        raise ValueError(f"{name} must have {dim} columns (GER dimension), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr


def _as_vector(values: Any, n: int, name: str, dtype: Any = np.float64) -> np.ndarray:
    """Return ``values`` as a finite (n,) array; a scalar is broadcast."""
    arr = np.asarray(values)
    if arr.ndim == 0:
        arr = np.full(n, arr)
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},) to match the positions, got shape {arr.shape}")
    if arr.dtype.kind in "fc" and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf")
    return arr.astype(dtype)


def _as_object_ids(object_ids: Any, n: int) -> np.ndarray:
    """Object ids as an int (n,) array; integer-valued floats (from a float buffer) are accepted."""
    arr = np.asarray(object_ids)
    if arr.ndim == 0:
        arr = np.full(n, arr)
    if arr.shape != (n,):
        raise ValueError(f"object_ids must have shape ({n},) to match the positions, got shape {arr.shape}")
    if arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr)):
            raise ValueError("object_ids must be integers (got non-integer or NaN values)")
    elif arr.dtype.kind not in "iu":
        raise ValueError(f"object_ids must be integers, got dtype {arr.dtype}")
    return arr.astype(np.int64)


def regularise_correlation(corr: np.ndarray, max_corr: float = DEFAULT_MAX_CORR) -> np.ndarray:
    """Clip off-diagonal correlations to [-max_corr, max_corr] and keep the matrix positive definite.

    In 2-D clipping |rho| <= max_corr is enough (eigenvalues 1 +- rho). In 3-D three clipped
    pairwise correlations can still be inconsistent, so the matrix is shrunk towards the
    identity until its smallest eigenvalue is at least 1 - max_corr, the same margin 2-D gets.
    """
    if not 0.0 <= max_corr < 1.0:
        raise ValueError(f"max_corr must be in [0, 1), got {max_corr}")
    r = np.clip(np.asarray(corr, dtype=np.float64), -max_corr, max_corr)
    np.fill_diagonal(r, 1.0)
    r = 0.5 * (r + r.T)
    floor = 1.0 - max_corr
    e_min = float(np.linalg.eigvalsh(r)[0])
    if e_min < floor - 1e-12:
        lam = (floor - e_min) / (1.0 - e_min)
        r = (1.0 - lam) * r + lam * np.eye(len(r))
    return r


# --------------------------------------------------------------------------- Gaussian fit


@dataclass(eq=False)
class GaussianParams:
    """One fitted Gaussian (report §4.5): mean, per-axis std, correlation matrix, sample count.

    ``corr`` is the full (d, d) correlation matrix; for d = 2, :attr:`rho` is its off-diagonal.
    Covariance = diag(sigma) @ corr @ diag(sigma).
    """

    mu: np.ndarray
    sigma: np.ndarray
    corr: np.ndarray
    n: int
    _corr_inv: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.mu = np.array(self.mu, dtype=np.float64).reshape(-1)
        d = _check_dim(self.mu.shape[0])
        self.sigma = np.array(self.sigma, dtype=np.float64).reshape(-1)
        self.corr = np.array(self.corr, dtype=np.float64)
        if self.sigma.shape != (d,):
            raise ValueError(f"sigma must have shape ({d},), got {self.sigma.shape}")
        if self.corr.shape != (d, d):
            raise ValueError(f"corr must have shape ({d}, {d}), got {self.corr.shape}")
        for name, arr in (("mu", self.mu), ("sigma", self.sigma), ("corr", self.corr)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"GaussianParams.{name} contains NaN or inf")
        if np.any(self.sigma <= 0):
            raise ValueError(f"sigma must be positive, got {self.sigma.tolist()}")
        if not np.allclose(np.diag(self.corr), 1.0) or not np.allclose(self.corr, self.corr.T):
            raise ValueError("corr must be a symmetric correlation matrix with unit diagonal")
        try:
            np.linalg.cholesky(self.corr)
        except np.linalg.LinAlgError:
            raise ValueError("corr must be positive definite (|rho| < 1)") from None
        if isinstance(self.n, bool) or int(self.n) != self.n or self.n < 0:
            raise ValueError(f"n must be a non-negative integer, got {self.n!r}")
        self.n = int(self.n)
        self._corr_inv = np.linalg.inv(self.corr)

    @property
    def dim(self) -> int:
        return int(self.mu.shape[0])

    @property
    def rho(self) -> float:
        """The x-y correlation (the report's rho); for d = 3 the (x, y) entry."""
        return float(self.corr[0, 1])

    @property
    def cov(self) -> np.ndarray:
        return self.sigma[:, None] * self.corr * self.sigma[None, :]

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe dict (plain lists and floats); ``rho`` is included for readability in 2-D."""
        out: dict[str, Any] = {
            "mu": self.mu.tolist(),
            "sigma": self.sigma.tolist(),
            "corr": self.corr.tolist(),
            "n": self.n,
        }
        if self.dim == 2:
            out["rho"] = self.rho
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> GaussianParams:
        """Inverse of :meth:`to_dict`; a 2-D dict may give ``rho`` instead of ``corr``."""
        try:
            mu, sigma = data["mu"], data["sigma"]
            if "corr" in data:
                corr = data["corr"]
            else:
                rho = float(data["rho"])
                corr = [[1.0, rho], [rho, 1.0]]
            return cls(mu=np.asarray(mu), sigma=np.asarray(sigma), corr=np.asarray(corr), n=data["n"])
        except KeyError as exc:
            raise ValueError(f"GaussianParams dict is missing {exc}") from None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, GaussianParams):
            return NotImplemented
        return (
            self.n == other.n
            and np.array_equal(self.mu, other.mu)
            and np.array_equal(self.sigma, other.sigma)
            and np.array_equal(self.corr, other.corr)
        )

    __hash__ = None  # type: ignore[assignment]  # mutable arrays


def fit_gaussian(
    points: np.ndarray,
    *,
    min_sigma: float = DEFAULT_MIN_SIGMA,
    max_corr: float = DEFAULT_MAX_CORR,
) -> GaussianParams:
    """Fit mean, std and correlation to final-state relative positions (report §4.5).

    Uses the sample mean and the *unbiased* sample std (ddof = 1, as ``np.std(ddof=1)`` and
    ``np.cov``); the correlation is ``np.corrcoef``'s (independent of ddof). Degenerate fits
    are guarded so R_g stays finite: each sigma is raised to ``min_sigma``; an axis whose raw
    spread is below ``min_sigma`` (e.g. all points equal) gets zero correlation with the
    others, since sub-floor variation carries no reliable correlation; |rho| is clipped to
    ``max_corr`` (see :func:`regularise_correlation`).

    Raises ValueError for fewer than 2 points, NaN/inf, or a dimension other than 2 or 3.
    """
    if not min_sigma > 0 or not math.isfinite(min_sigma):
        raise ValueError(f"min_sigma must be a positive finite number, got {min_sigma}")
    pts = _as_points(points, None, "points")
    n = pts.shape[0]
    if n < 2:
        raise ValueError(f"fit_gaussian needs at least 2 points for a sample std, got {n}")
    mu = pts.mean(axis=0)
    cov = np.atleast_2d(np.cov(pts, rowvar=False, ddof=1))
    std = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    ok = std >= min_sigma
    corr = np.eye(pts.shape[1])
    if np.count_nonzero(ok) >= 2:
        idx = np.flatnonzero(ok)
        sub = cov[np.ix_(idx, idx)] / np.outer(std[idx], std[idx])
        corr[np.ix_(idx, idx)] = sub
    corr = regularise_correlation(corr, max_corr)
    sigma = np.maximum(std, min_sigma)
    return GaussianParams(mu=mu, sigma=sigma, corr=corr, n=n)


def gaussian_reward(params: GaussianParams, points: np.ndarray) -> np.ndarray:
    """Unscaled Gaussian R_g in [0, 1], equal to 1 at the mean (report §4.5).

    2-D: exp(-1/(2(1-rho^2)) [dx^2/sx^2 + dy^2/sy^2 - 2 rho dx dy/(sx sy)]), the report's
    formula; 3-D: exp(-0.5 (x-mu)^T Sigma^-1 (x-mu)), which is the same thing in 2-D.
    ``points`` is (n, d) -> returns (n,); a single (d,) point -> returns shape ().
    """
    single = np.ndim(points) == 1
    pts = _as_points(points, params.dim, "points")
    z = (pts - params.mu) / params.sigma  # standardised offsets dx/sx, dy/sy (, dz/sz)
    if params.dim == 2:
        rho = params.rho
        q = (z[:, 0] ** 2 + z[:, 1] ** 2 - 2.0 * rho * z[:, 0] * z[:, 1]) / (1.0 - rho**2)
    else:
        q = _mahalanobis_sq(params, z)
    out = np.exp(-0.5 * np.clip(q, 0.0, None))
    return out[0] if single else out


def _mahalanobis_sq(params: GaussianParams, z: np.ndarray) -> np.ndarray:
    """(x-mu)^T Sigma^-1 (x-mu) from standardised offsets z: z^T corr^-1 z (any d)."""
    return np.einsum("ni,ij,nj->n", z, params._corr_inv, z)


def error_bound(mode: str | None) -> float:
    """PER priority cap (report §4.2/§4.5): 2.0 with additive GER (R_new in [0, 2]), else 1.0.

    ``mode`` None means GER is off. Potential shaping keeps 1.0: its shaping term averages
    out of the return (Ng et al. 1999), though one step's R + F lies in [-1, 1 + gamma].
    """
    if mode is None:
        return 1.0
    if mode not in MODES:
        raise ValueError(f"unknown GER mode {mode!r}; expected one of {MODES} or None")
    return 2.0 if mode in ADDITIVE_MODES else 1.0


# --------------------------------------------------------------------------- per-object reward


class GaussianExtrinsicReward:
    """Per-object GER with a pooled fallback, in one of three modes (see the module docstring).

    ``params`` maps object id -> fit for objects with at least ``min_successes`` successes;
    ``pooled`` is a fit on all successes (any object), used for the others; an object with
    neither gets R_g = 0. ``counts`` records each object's successes in the last fit.
    """

    def __init__(
        self,
        dim: int = 2,
        mode: str = "prior",
        *,
        min_successes: int = DEFAULT_MIN_SUCCESSES,
        refit_every: int = DEFAULT_REFIT_EVERY,
        min_sigma: float = DEFAULT_MIN_SIGMA,
        max_corr: float = DEFAULT_MAX_CORR,
    ) -> None:
        self.dim = _check_dim(int(dim))
        if mode not in MODES:
            raise ValueError(f"unknown GER mode {mode!r}; expected one of {MODES}")
        if int(min_successes) != min_successes or min_successes < 2:
            raise ValueError(f"min_successes must be an integer >= 2 (a fit needs 2), got {min_successes}")
        if int(refit_every) != refit_every or refit_every < 1:
            raise ValueError(f"refit_every must be a positive integer, got {refit_every}")
        if not min_sigma > 0 or not math.isfinite(min_sigma):
            raise ValueError(f"min_sigma must be a positive finite number, got {min_sigma}")
        if not 0.0 <= max_corr < 1.0:
            raise ValueError(f"max_corr must be in [0, 1), got {max_corr}")
        self.mode = mode
        self.min_successes = int(min_successes)
        self.refit_every = int(refit_every)
        self.min_sigma = float(min_sigma)
        self.max_corr = float(max_corr)
        self.params: dict[int, GaussianParams] = {}
        self.pooled: GaussianParams | None = None
        self.counts: dict[int, int] = {}
        self.last_fit_episode: int | None = None

    # ------------------------------------------------------------------ fitting

    def fit(
        self,
        object_ids: Sequence[int] | np.ndarray,
        final_rel_positions: np.ndarray,
        successes: Sequence[bool] | np.ndarray,
        *,
        episode: int | None = None,
    ) -> None:
        """Refit from scratch on the final-state relative positions of successful episodes.

        ``successes`` is a bool mask (or rewards: > 0 counts as a success). Replaces any
        previous fit. ``episode`` (the trainer's episode count) is recorded for
        :meth:`refit_due`. Needs at least 2 successes in total for the pooled fit.
        """
        pts = _as_points(final_rel_positions, self.dim, "final_rel_positions")
        n = pts.shape[0]
        ids = _as_object_ids(object_ids, n)
        ok = _as_vector(successes, n, "successes") > 0
        ids, pts = ids[ok], pts[ok]
        params: dict[int, GaussianParams] = {}
        counts: dict[int, int] = {}
        for obj in np.unique(ids):
            mask = ids == obj
            counts[int(obj)] = int(np.count_nonzero(mask))
            if counts[int(obj)] >= self.min_successes:
                params[int(obj)] = self._fit(pts[mask])
        self.params = params
        self.counts = counts
        self.pooled = self._fit(pts) if len(pts) >= 2 else None
        if episode is not None:
            self.last_fit_episode = int(episode)

    def fit_from_transitions(
        self,
        object_ids: Sequence[int] | np.ndarray,
        next_rel_positions: np.ndarray,
        rewards: Sequence[float] | np.ndarray,
        *,
        episode: int | None = None,
    ) -> None:
        """``from_scratch`` refit (report §7): fit on the buffer's transitions with R > 0.

        ``rewards`` must be the original grasp reward R, not R_new (with additive GER every
        R_new is > 0), so the buffer should keep R beside the shaped reward. Afterwards the
        caller relabels the buffer's R_new with :meth:`shaped_reward` (report §7).
        """
        self.fit(object_ids, next_rel_positions, rewards, episode=episode)

    def _fit(self, pts: np.ndarray) -> GaussianParams:
        return fit_gaussian(pts, min_sigma=self.min_sigma, max_corr=self.max_corr)

    def params_for(self, object_id: int) -> GaussianParams | None:
        """The fit R_g uses for ``object_id``: its own, else the pooled one, else None."""
        return self.params.get(int(object_id), self.pooled)

    def refit_due(self, episode: int) -> bool:
        """``from_scratch`` only: True once ``refit_every`` episodes have passed since the last fit."""
        if self.mode != "from_scratch":
            return False
        if self.last_fit_episode is None:
            return True
        return episode - self.last_fit_episode >= self.refit_every

    # ------------------------------------------------------------------ rewards

    def extrinsic(
        self, object_ids: Sequence[int] | np.ndarray | int, rel_positions: np.ndarray
    ) -> np.ndarray:
        """R_g per state (report §4.5); 0.0 for objects with no own and no pooled fit.

        ``rel_positions`` (n, d) -> (n,); ``object_ids`` is (n,) or one id for all rows.
        """
        pts = _as_points(rel_positions, self.dim, "rel_positions")
        ids = _as_object_ids(object_ids, pts.shape[0])
        out = np.zeros(pts.shape[0], dtype=np.float64)
        for obj in np.unique(ids):
            params = self.params_for(int(obj))
            if params is not None:
                mask = ids == obj
                out[mask] = gaussian_reward(params, pts[mask])
        return out

    def shaped_reward(
        self,
        reward: Sequence[float] | np.ndarray | float,
        object_ids: Sequence[int] | np.ndarray | int,
        rel_positions: np.ndarray | None,
        next_rel_positions: np.ndarray,
        gamma: float,
        dones: Sequence[bool] | np.ndarray | bool,
    ) -> np.ndarray:
        """R_new for a batch of transitions (s, a, R, s', done).

        - ``prior`` / ``from_scratch``: R + R_g(s') (report §4.5), in [0, 2] for R in [0, 1];
          ``rel_positions``, ``gamma`` and ``dones`` are not used (R_g is given at every
          state, terminal ones included, report §7).
        - ``potential``: R + gamma * Phi(s') * (1 - done) - Phi(s), Phi = R_g
          (Ng et al. 1999). ``dones`` must be the flag the learner uses to stop bootstrapping
          (true terminations, not time-limit truncations), so Phi(terminal) = 0 exactly where
          the return ends and the shaping telescopes to -Phi(s_0).
        """
        nxt = _as_points(next_rel_positions, self.dim, "next_rel_positions")
        n = nxt.shape[0]
        r = _as_vector(reward, n, "reward")
        ids = _as_object_ids(object_ids, n)
        phi_next = self.extrinsic(ids, nxt)
        if self.mode in ADDITIVE_MODES:
            return r + phi_next
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma}")
        if rel_positions is None:
            raise ValueError("potential mode needs rel_positions (the state s before the action)")
        cur = _as_points(rel_positions, self.dim, "rel_positions")
        if cur.shape[0] != n:
            raise ValueError(f"rel_positions has {cur.shape[0]} rows but next_rel_positions has {n}")
        done = _as_vector(dones, n, "dones").astype(bool)
        phi = self.extrinsic(ids, cur)
        return r + gamma * np.where(done, 0.0, phi_next) - phi

    # ------------------------------------------------------------------ persistence

    def state_dict(self) -> dict[str, Any]:
        """JSON-safe state (config + fits) for checkpoint sidecars and logs; object ids become str keys."""
        return {
            "version": _STATE_VERSION,
            "dim": self.dim,
            "mode": self.mode,
            "min_successes": self.min_successes,
            "refit_every": self.refit_every,
            "min_sigma": self.min_sigma,
            "max_corr": self.max_corr,
            "params": {str(k): v.to_dict() for k, v in sorted(self.params.items())},
            "pooled": None if self.pooled is None else self.pooled.to_dict(),
            "counts": {str(k): v for k, v in sorted(self.counts.items())},
            "last_fit_episode": self.last_fit_episode,
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore config and fits from :meth:`state_dict` (exact: floats survive JSON)."""
        version = state.get("version")
        if version != _STATE_VERSION:
            raise ValueError(f"unsupported GER state version {version!r} (expected {_STATE_VERSION})")
        try:
            fresh = GaussianExtrinsicReward(
                dim=state["dim"],
                mode=state["mode"],
                min_successes=state["min_successes"],
                refit_every=state["refit_every"],
                min_sigma=state["min_sigma"],
                max_corr=state["max_corr"],
            )
            params = {int(k): GaussianParams.from_dict(v) for k, v in state["params"].items()}
            pooled = None if state["pooled"] is None else GaussianParams.from_dict(state["pooled"])
            counts = {int(k): int(v) for k, v in state["counts"].items()}
            last = state["last_fit_episode"]
        except KeyError as exc:
            raise ValueError(f"GER state dict is missing {exc}") from None
        for p in [*params.values(), *([pooled] if pooled is not None else [])]:
            if p.dim != fresh.dim:
                raise ValueError(f"GER state has a {p.dim}-D fit but dim is {fresh.dim}")
        self.__dict__.update(fresh.__dict__)
        self.params, self.pooled, self.counts = params, pooled, counts
        self.last_fit_episode = None if last is None else int(last)

    @classmethod
    def from_state_dict(cls, state: Mapping[str, Any]) -> GaussianExtrinsicReward:
        ger = cls()
        ger.load_state_dict(state)
        return ger

    def summary(self) -> str:
        """Human-readable lines: mode, then one line per object and the pooled fit."""
        axes = "xyz"[: self.dim]
        lines = [f"GER mode={self.mode} dim={self.dim} min_successes={self.min_successes}"]

        def describe(p: GaussianParams) -> str:
            mu = ", ".join(f"{a}={m:+.4f}" for a, m in zip(axes, p.mu, strict=True))
            sd = ", ".join(f"{a}={s:.4f}" for a, s in zip(axes, p.sigma, strict=True))
            iu = np.triu_indices(self.dim, 1)
            rho = ", ".join(
                f"{axes[i]}{axes[j]}={p.corr[i, j]:+.3f}" for i, j in zip(iu[0], iu[1], strict=True)
            )
            return f"n={p.n} mu=({mu}) sigma=({sd}) rho=({rho})"

        for obj in sorted(set(self.counts) | set(self.params)):
            if obj in self.params:
                lines.append(f"  object {obj}: {describe(self.params[obj])}")
            else:
                fallback = "pooled fit" if self.pooled is not None else "no fit, R_g = 0"
                lines.append(f"  object {obj}: {self.counts.get(obj, 0)} successes -> {fallback}")
        lines.append(f"  pooled: {describe(self.pooled) if self.pooled is not None else 'none'}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (
            f"GaussianExtrinsicReward(dim={self.dim}, mode={self.mode!r}, objects={sorted(self.params)}, "
            f"pooled={'yes' if self.pooled is not None else 'no'})"
        )
