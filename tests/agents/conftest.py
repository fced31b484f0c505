"""Agents tests run on one CPU thread: the machine is shared and the nets are small."""

import numpy as np
import pytest
import torch

from kuka_rl.agents import Batch

torch.set_num_threads(1)


def _random_batch(rng: np.random.Generator, n: int, obs_dim: int, action_dim: int, discrete: bool = False) -> Batch:
    """A batch of random transitions with float32 fields (int64 actions when discrete)."""
    if discrete:
        action = rng.integers(action_dim, size=n).astype(np.int64)
    else:
        action = rng.uniform(-1, 1, (n, action_dim)).astype(np.float32)
    return Batch(
        obs=rng.standard_normal((n, obs_dim), dtype=np.float32),
        action=action,
        reward=rng.standard_normal(n, dtype=np.float32),
        next_obs=rng.standard_normal((n, obs_dim), dtype=np.float32),
        done=(rng.random(n) < 0.3).astype(np.float32),
        weights=np.ones(n, dtype=np.float32),
    )


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture
def make_batch():
    """``make_batch(rng, n, obs_dim, action_dim, discrete=False)`` -> a random ``Batch``."""
    return _random_batch
