"""TD3 (Fujimoto et al. 2018) and SAC (Haarnoja et al. 2018)."""

import numpy as np
import pytest
import torch

from kuka_rl.agents import AGENTS, SAC, TD3, Batch, SACConfig, TD3Config, make_agent


def one_step_batch(rng: np.random.Generator, n: int = 128) -> Batch:
    obs = np.ones((n, 1), np.float32)
    action = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
    return Batch(obs, action, -((action[:, 0] - 0.5) ** 2), obs, np.ones(n, np.float32))


def zero_linear(layer: torch.nn.Linear, action_weight: float = 0.0) -> None:
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.zero_()
        layer.weight[:, -1] = action_weight


def test_td3_clipped_double_q_target():
    """Q'_1 = 2a, Q'_2 = 3a + 1, mu' = 0, no smoothing noise: y = r + gamma min(0, 1) = r."""
    agent = TD3(1, 1, TD3Config(hidden_sizes=(), gamma=1.0, target_noise=0.0))
    zero_linear(agent.actor_target.net[0])
    zero_linear(agent.critic_target.q1.net[0], 2.0)
    zero_linear(agent.critic_target.q2.net[0], 3.0)
    with torch.no_grad():
        agent.critic_target.q2.net[0].bias.fill_(1.0)
    zero_linear(agent.critic.q1.net[0])
    zero_linear(agent.critic.q2.net[0], 1.0)  # Q_2(s, a) = a
    batch = Batch(
        np.ones((2, 1), np.float32),
        np.array([[0.5], [-0.25]], np.float32),
        np.array([1.0, 2.0], np.float32),
        np.ones((2, 1), np.float32),
        np.zeros(2, np.float32),
    )
    info = agent.update(batch)
    # y = r; |y - Q_1| = |r|, |y - Q_2| = |r - a|: the larger is reported (LAP).
    np.testing.assert_allclose(info["td_errors"], [1.0, 2.25], rtol=1e-6)


def test_td3_target_smoothing_noise_is_clipped():
    """mu' = 0 and Q'(s', a) = a: y = a~ exposes the smoothing noise; sigma 100 must be clipped to 0.5."""
    agent = TD3(1, 1, TD3Config(hidden_sizes=(), gamma=1.0, target_noise=100.0, target_noise_clip=0.5))
    for layer in (agent.actor_target.net[0], agent.critic.q1.net[0], agent.critic.q2.net[0]):
        zero_linear(layer)
    zero_linear(agent.critic_target.q1.net[0], 1.0)
    zero_linear(agent.critic_target.q2.net[0], 1.0)
    n = 512
    batch = Batch(
        np.ones((n, 1), np.float32),
        np.zeros((n, 1), np.float32),
        np.zeros(n, np.float32),
        np.ones((n, 1), np.float32),
        np.zeros(n, np.float32),
    )
    td = agent.update(batch)["td_errors"]
    assert td.max() <= 0.5 + 1e-6 and np.mean(td == np.float32(0.5)) > 0.95


def test_td3_delays_the_actor_and_the_targets(rng, make_batch):
    agent = TD3(3, 2, TD3Config(hidden_sizes=(8,), policy_delay=2))
    actor0 = [p.clone() for p in agent.actor.parameters()]
    target0 = [p.clone() for p in agent.critic_target.parameters()]
    info = agent.update(make_batch(rng, 16, 3, 2))
    assert "actor_loss" not in info
    assert all(torch.equal(a, b) for a, b in zip(agent.actor.parameters(), actor0, strict=True))
    assert all(torch.equal(a, b) for a, b in zip(agent.critic_target.parameters(), target0, strict=True))
    info = agent.update(make_batch(rng, 16, 3, 2))
    assert "actor_loss" in info
    assert not any(torch.equal(a, b) for a, b in zip(agent.actor.parameters(), actor0, strict=True))
    assert not any(torch.equal(a, b) for a, b in zip(agent.critic_target.parameters(), target0, strict=True))


def test_sac_defaults_and_alpha_tuning(rng, make_batch):
    agent = SAC(3, 2, SACConfig(hidden_sizes=(16,)))
    assert agent.target_entropy == -2.0 and agent.alpha == pytest.approx(1.0)
    for _ in range(5):
        info = agent.update(make_batch(rng, 32, 3, 2))
    # The initial policy (std ~ 1) has entropy far above -act_dim, so alpha must fall.
    assert info["entropy"] > -2.0 and agent.alpha < 1.0
    assert {"critic_loss", "actor_loss", "alpha", "alpha_loss", "entropy", "td_errors"} <= set(info)
    fixed = SAC(3, 2, SACConfig(hidden_sizes=(16,), autotune=False, init_alpha=0.2))
    fixed.update(make_batch(rng, 32, 3, 2))
    assert fixed.alpha == pytest.approx(0.2)


@pytest.mark.parametrize("name", [n for n, cls in AGENTS.items() if not cls.discrete])
def test_continuous_act_shapes_bounds_and_exploration(name):
    agent = make_agent(name, 4, 3, hidden_sizes=[16])
    obs = np.random.default_rng(0).standard_normal((64, 4)).astype(np.float32) * 10
    greedy = agent.act(obs, explore=False)
    np.testing.assert_array_equal(greedy, agent.act(obs, explore=False))
    explored = agent.act(obs, explore=True)
    for a in (greedy, explored):
        assert a.shape == (64, 3) and a.dtype == np.float32 and np.all(np.abs(a) <= 1.0)
    assert not np.array_equal(explored, greedy)
    assert agent.act(obs[0], explore=True).shape == (3,)
    with pytest.raises(ValueError, match="obs must have shape"):
        agent.act(np.zeros(5, np.float32))


@pytest.mark.parametrize(
    ("name", "hyperparams"),
    [("td3", {"actor_lr": 3e-4}), ("sac", {"autotune": False, "init_alpha": 0.01})],
)
def test_learns_a_one_step_bandit(name, hyperparams):
    """reward = -(a - 0.5)^2; SAC with a small fixed alpha so that entropy does not pull the mean."""
    agent = make_agent(name, 1, 1, seed=0, hidden_sizes=[64, 64], **hyperparams)
    rng = np.random.default_rng(0)
    for _ in range(400):
        agent.update(one_step_batch(rng))
    assert abs(float(agent.act(np.ones(1, np.float32), explore=False)[0]) - 0.5) < 0.1


@pytest.mark.parametrize("name", ["td3", "sac"])
def test_critic_layer_norm_is_in_the_critics_only_and_survives_a_checkpoint(name):
    agent = make_agent(name, 3, 2, seed=0, hidden_sizes=(16, 8), critic_layer_norm=True)
    norms = [m for m in agent.critic.modules() if isinstance(m, torch.nn.LayerNorm)]
    assert len(norms) == 4  # two critics x two hidden layers
    assert not any(isinstance(m, torch.nn.LayerNorm) for m in agent.actor.modules())
    agent.update(Batch(np.ones((32, 3), np.float32), np.zeros((32, 2), np.float32), np.ones(32, np.float32),
                       np.ones((32, 3), np.float32), np.ones(32, np.float32)))
    again = make_agent(name, 3, 2, seed=1, hidden_sizes=(16, 8), critic_layer_norm=True)
    again.load_state_dict(agent.state_dict())
    obs = np.ones((5, 3), np.float32)
    with torch.no_grad():
        q = agent.critic.q1(torch.from_numpy(obs), torch.zeros(5, 2))
        q_again = again.critic.q1(torch.from_numpy(obs), torch.zeros(5, 2))
    assert torch.equal(q, q_again)


def test_a_residual_actor_starts_from_the_scripted_controller_and_learns_past_the_clip():
    import numpy as np

    from kuka_rl.agents.networks import ResidualActor
    from kuka_rl.envs.scripted import scripted_action

    class Fixed(torch.nn.Module):
        def __init__(self, value: torch.Tensor) -> None:
            super().__init__()
            self.value = torch.nn.Parameter(value)

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            return self.value.expand(obs.shape[0], -1)

    obs = np.random.default_rng(0).normal(0.0, 0.1, (64, 10)).astype(np.float32)
    for hack, dims in ((True, 3), (False, 4)):
        actor = ResidualActor(Fixed(torch.zeros(dims)), dims)
        want = np.stack([scripted_action(o, height_hack=hack) for o in obs])
        assert np.allclose(actor(torch.from_numpy(obs)).detach().numpy(), want, atol=1e-6)
    push = Fixed(torch.full((3,), 2.5))  # far past the bound: the output is clipped, the gradient is not cut
    actor = ResidualActor(push, 3)
    out = actor(torch.from_numpy(obs))
    assert out.max() <= 1.0 and out.min() >= -1.0
    out.sum().backward()
    assert torch.all(push.value.grad == obs.shape[0])
    with pytest.raises(ValueError, match="3 or 4 dims"):
        ResidualActor(push, 2)


def test_a_residual_actor_on_the_footprint_is_the_footprint_controller_plus_its_correction():
    import numpy as np

    from kuka_rl.agents.networks import ResidualActor
    from kuka_rl.envs.scripted import scripted_action
    from kuka_rl.task import feature_names

    names = feature_names(include_object_footprint=True, include_object_silhouette=True)
    columns = [names.index(n) for n in ("footprint_dx", "footprint_dy", "footprint_axis_sin2", "footprint_axis_cos2")]
    rng = np.random.default_rng(2)
    obs = rng.normal(0.0, 0.1, (256, len(names))).astype(np.float32)
    angle = rng.uniform(-np.pi, np.pi, 256)  # every axis angle, both sides of the half-turn wrap
    obs[:, columns[2]], obs[:, columns[3]] = np.sin(angle), np.cos(angle)
    for hack, dims in ((True, 3), (False, 4)):
        zero = torch.nn.Linear(len(names), dims)
        torch.nn.init.zeros_(zero.weight), torch.nn.init.zeros_(zero.bias)
        actor = ResidualActor(zero, dims, columns)
        want = np.stack([scripted_action(o, height_hack=hack, names=names) for o in obs])
        assert np.abs(want[:, -1]).max() > 0.9  # the controller turns: the base is not the plain one
        np.testing.assert_allclose(actor(torch.from_numpy(obs)).detach().numpy(), want, atol=1e-5)
    with pytest.raises(ValueError, match="4 column indices"):
        ResidualActor(zero, 3, columns[:3])


def test_the_config_gives_a_residual_on_footprint_features_the_footprint_controller():
    from kuka_rl.config import agent_kwargs, load_config, sim_feature_names

    config = load_config("config/recipe.yaml", {"learner_node.agent_params.residual": True,
                                                "sim_node.include_object_silhouette": True})
    params = agent_kwargs(config)
    names = sim_feature_names(config)
    assert [names[c] for c in params["residual_footprint_columns"]] == [
        "footprint_dx", "footprint_dy", "footprint_axis_sin2", "footprint_axis_cos2"]
    agent = make_agent("td3", len(names), 3, seed=0, **params)
    assert agent.actor.footprint == params["residual_footprint_columns"]
    again = make_agent(**agent.hparams())  # what a checkpoint or exported policy rebuilds
    assert again.actor.footprint == agent.actor.footprint
    assert "residual_footprint_columns" not in agent_kwargs(load_config("config/recipe.yaml"))
    plain = load_config("config/td3.yaml", {"learner_node.agent_params.residual": True})  # no footprint
    assert "residual_footprint_columns" not in agent_kwargs(plain)


def test_td3_residual_acts_as_the_scripted_controller_plus_its_small_initial_correction():
    import numpy as np

    from kuka_rl.envs.scripted import scripted_action

    obs = np.random.default_rng(1).normal(0.0, 0.1, 10).astype(np.float32)
    agent = make_agent("td3", 10, 3, seed=0, residual=True)
    plain = make_agent("td3", 10, 3, seed=0)
    assert np.allclose(agent.act(obs, explore=False), np.clip(scripted_action(obs) + plain.act(obs, explore=False),
                                                               -1, 1), atol=1e-6)
    batch = Batch(np.tile(obs, (8, 1)), np.zeros((8, 3), np.float32), np.ones(8, np.float32), np.tile(obs, (8, 1)),
                  np.ones(8, np.float32))
    assert np.isfinite(agent.update(batch)["critic_loss"])


class CliffQ(torch.nn.Module):
    """Q(s, a) = a up to a = 0.5, then falling 20 times as steeply: the best action is on a knife-edge."""

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        a = action[:, 0]
        return torch.where(a <= 0.5, a, 0.5 - 20.0 * (a - 0.5))


def _actor_after_ascent(actor_smoothing: float) -> float:
    agent = TD3(1, 1, TD3Config(hidden_sizes=(), actor_lr=1e-2, actor_smoothing=actor_smoothing), seed=3)
    agent.critic.q1 = CliffQ()
    obs = torch.ones(256, 1)
    for _ in range(1500):
        loss = agent.actor_loss(obs)
        agent.actor_opt.zero_grad()
        loss.backward()
        agent.actor_opt.step()
    return float(agent.actor(obs[:1]).detach()[0, 0])


def test_td3_actor_smoothing_moves_the_action_off_the_knife_edge():
    """Plain TD3 climbs to the edge (0.5); with sigma = 0.1 the actor ascends E Q(a + eps), whose maximum is where
    P(eps > 0.5 - a) = 1/21, a = 0.5 - 1.67 sigma = 0.33."""
    assert abs(_actor_after_ascent(0.0) - 0.5) < 0.03
    assert abs(_actor_after_ascent(0.1) - (0.5 - 1.668 * 0.1)) < 0.04


def test_td3_actor_smoothing_off_is_the_plain_objective():
    agent = TD3(3, 2, TD3Config(hidden_sizes=(8,)), seed=1)
    obs = torch.randn(16, 3)
    expected = -agent.critic.q1(obs, agent.actor(obs)).mean()
    assert torch.equal(agent.actor_loss(obs), expected)
