"""Exploration noise for deterministic policies (DDPG, TD3).

The report's behaviour policy is pi_b(s) = pi(s) + N(0, 1) (section 3); the agent clips the noisy action
back to [-1, 1]. Lillicrap et al. (2015, section 7) used Ornstein-Uhlenbeck noise (theta 0.15,
sigma 0.2) for temporally correlated exploration; both are offered. Each noise draws from a numpy
``Generator`` so that a seeded run is reproducible.
"""

from __future__ import annotations

import numpy as np


class ActionNoise:
    """Interface: ``noise(shape)`` returns float32 noise of that shape; ``reset()`` starts an episode."""

    def __call__(self, shape: tuple[int, ...]) -> np.ndarray:
        raise NotImplementedError

    def reset(self) -> None:
        """Called at the start of every episode. Stateless noises ignore it."""


class GaussianNoise(ActionNoise):
    """i.i.d. N(0, sigma^2) per action dimension; sigma = 1 in the report (section 3)."""

    def __init__(self, sigma: float = 1.0, rng: np.random.Generator | int | None = None) -> None:
        if sigma < 0:
            raise ValueError(f"sigma must be >= 0, got {sigma}")
        self.sigma = float(sigma)
        self.rng = np.random.default_rng(rng)

    def __call__(self, shape: tuple[int, ...]) -> np.ndarray:
        return self.rng.normal(0.0, self.sigma, size=shape).astype(np.float32)

    def __repr__(self) -> str:
        return f"GaussianNoise(sigma={self.sigma})"


class OrnsteinUhlenbeckNoise(ActionNoise):
    """x <- x + theta (mu - x) dt + sigma sqrt(dt) N(0, 1); defaults from Lillicrap et al. (2015).

    The state has the shape of the last call (one row per environment for batched acting) and goes
    back to ``x0`` (zeros by default) on ``reset()``; a call with a new shape also restarts it.
    """

    def __init__(
        self,
        theta: float = 0.15,
        sigma: float = 0.2,
        dt: float = 1e-2,
        mu: float = 0.0,
        x0: float = 0.0,
        rng: np.random.Generator | int | None = None,
    ) -> None:
        self.theta, self.sigma, self.dt, self.mu, self.x0 = float(theta), float(sigma), float(dt), mu, x0
        self.rng = np.random.default_rng(rng)
        self._x: np.ndarray | None = None

    def __call__(self, shape: tuple[int, ...]) -> np.ndarray:
        if self._x is None or self._x.shape != tuple(shape):
            self._x = np.full(shape, self.x0, dtype=np.float64)
        self._x = (
            self._x
            + self.theta * (self.mu - self._x) * self.dt
            + self.sigma * np.sqrt(self.dt) * self.rng.standard_normal(shape)
        )
        return self._x.astype(np.float32)

    def reset(self) -> None:
        self._x = None

    def __repr__(self) -> str:
        return f"OrnsteinUhlenbeckNoise(theta={self.theta}, sigma={self.sigma}, dt={self.dt})"


NOISE_KINDS = ("gaussian", "ou", "none")


def make_noise(kind: str, sigma: float, rng: np.random.Generator | int | None = None) -> ActionNoise | None:
    """Builds the exploration noise an agent config names: "gaussian", "ou" or "none"."""
    if kind == "gaussian":
        return GaussianNoise(sigma, rng)
    if kind == "ou":
        return OrnsteinUhlenbeckNoise(sigma=sigma, rng=rng)
    if kind == "none":
        return None
    raise ValueError(f"unknown noise kind {kind!r}; valid: {', '.join(NOISE_KINDS)}")
