"""Prioritized replay's importance-sampling weights scale the TD loss of every agent."""

import dataclasses

import numpy as np
import pytest
import torch

from kuka_rl.agents import AGENTS, make_agent

OBS_DIM, ACT_DIM, N_ACTIONS = 4, 2, 3
FIELDS = ("obs", "action", "reward", "next_obs", "done")


def critic_params(agent) -> list[torch.Tensor]:
    module = agent.q if agent.discrete else agent.critic
    return [p.detach().clone() for p in module.parameters()]


def pair(name: str):
    """Two identical agents."""
    dim = N_ACTIONS if name == "ddqn" else ACT_DIM
    return tuple(make_agent(name, OBS_DIM, dim, seed=7, hidden_sizes=[16, 16]) for _ in range(2))


@pytest.mark.parametrize("name", list(AGENTS))
def test_a_zero_weight_sample_contributes_no_gradient(name, rng, make_batch):
    discrete = name == "ddqn"
    dim = N_ACTIONS if discrete else ACT_DIM
    batch = make_batch(rng, 8, OBS_DIM, dim, discrete)
    other = make_batch(rng, 8, OBS_DIM, dim, discrete)
    altered = dataclasses.replace(batch, **{f: getattr(batch, f).copy() for f in FIELDS})
    for f in FIELDS:  # sample 3 becomes a different transition
        getattr(altered, f)[3] = getattr(other, f)[3]

    for weight, same in ((0.0, True), (1.0, False)):
        batch.weights[3] = weight
        altered.weights = batch.weights
        a, b = pair(name)
        a.update(batch)
        b.update(altered)
        equal = all(torch.equal(x, y) for x, y in zip(critic_params(a), critic_params(b), strict=True))
        assert equal == same


@pytest.mark.parametrize("name", list(AGENTS))
def test_weights_multiply_the_loss(name, rng, make_batch):
    a, b = pair(name)
    batch = make_batch(rng, 8, OBS_DIM, N_ACTIONS if name == "ddqn" else ACT_DIM, name == "ddqn")
    doubled = dataclasses.replace(batch, weights=2 * batch.weights)
    key = "loss" if name == "ddqn" else "critic_loss"
    la, lb = a.update(batch), b.update(doubled)
    assert lb[key] == pytest.approx(2 * la[key], rel=1e-5)
    np.testing.assert_allclose(la["td_errors"], lb["td_errors"], rtol=1e-6)  # errors themselves unweighted
