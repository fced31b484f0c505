"""Networks and exploration noise."""

import numpy as np
import pytest
import torch
from torch.distributions import Normal, TransformedDistribution
from torch.distributions.transforms import TanhTransform

from kuka_rl.agents.networks import DeterministicActor, QCritic, TanhGaussianActor, mlp
from kuka_rl.agents.noise import GaussianNoise, OrnsteinUhlenbeckNoise, make_noise


def test_default_networks_are_the_reports_400_300():
    actor, critic = DeterministicActor(8, 3), QCritic(8, 3)
    assert [m.out_features for m in actor.net if isinstance(m, torch.nn.Linear)] == [400, 300, 3]
    assert [m.in_features for m in critic.net if isinstance(m, torch.nn.Linear)] == [11, 400, 300]
    out = actor(torch.randn(5, 8) * 100)
    assert out.shape == (5, 3) and out.abs().max() <= 1.0
    assert critic(torch.randn(5, 8), out).shape == (5,)


def test_final_layer_init_is_small():
    net = mlp(4, [8], 2, final_init=3e-3)
    assert net[-1].weight.abs().max() <= 3e-3 and net[-1].bias.abs().max() <= 3e-3


def test_tanh_gaussian_log_prob_matches_torch_distributions():
    torch.manual_seed(0)
    actor = TanhGaussianActor(3, 2, (16,))
    obs = torch.randn(64, 3)
    gen = torch.Generator().manual_seed(1)
    action, log_prob = actor.sample(obs, gen)
    mean, log_std = actor(obs)
    reference = TransformedDistribution(Normal(mean, log_std.exp()), [TanhTransform()])
    torch.testing.assert_close(
        log_prob, reference.log_prob(action.clamp(-0.999999, 0.999999)).sum(-1), rtol=1e-3, atol=1e-3
    )
    assert action.abs().max() < 1.0


def test_gaussian_noise_is_seeded_with_sigma():
    a, b = GaussianNoise(0.5, rng=3), GaussianNoise(0.5, rng=3)
    x = a((20000, 3))
    np.testing.assert_array_equal(x, b((20000, 3)))
    assert x.dtype == np.float32 and abs(x.std() - 0.5) < 0.01 and abs(x.mean()) < 0.01
    with pytest.raises(ValueError):
        GaussianNoise(-1.0)


def test_ou_noise_follows_its_equation_and_resets():
    ou = OrnsteinUhlenbeckNoise(theta=0.15, sigma=0.0, dt=1e-2, x0=1.0)
    np.testing.assert_allclose(ou((2,)), [1 - 0.15e-2] * 2, rtol=1e-6)
    np.testing.assert_allclose(ou((2,)), [(1 - 0.15e-2) ** 2] * 2, rtol=1e-6)
    ou.reset()
    np.testing.assert_allclose(ou((2,)), [1 - 0.15e-2] * 2, rtol=1e-6)
    correlated = OrnsteinUhlenbeckNoise(rng=0)
    x = np.stack([correlated((1,))[0] for _ in range(2000)])
    assert np.corrcoef(x[:-1], x[1:])[0, 1] > 0.9  # temporally correlated, unlike Gaussian noise


def test_make_noise_choices():
    assert isinstance(make_noise("gaussian", 1.0), GaussianNoise)
    assert isinstance(make_noise("ou", 0.2), OrnsteinUhlenbeckNoise)
    assert make_noise("none", 0.0) is None
    with pytest.raises(ValueError, match="gaussian, ou, none"):
        make_noise("pink", 1.0)
