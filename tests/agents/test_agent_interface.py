"""The shared interface: factory, Polyak averaging, batch conversion, state dicts."""

import json

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file
from torch import nn

from kuka_rl.agents import AGENTS, Agent, make_agent, make_config, polyak_update
from kuka_rl.agents.base import to_tensor_batch

OBS_DIM, ACT_DIM, N_ACTIONS = 5, 2, 4
SMALL = {"hidden_sizes": [32, 16]}


def small_agent(name: str, seed: int = 0, **kw) -> Agent:
    dim = N_ACTIONS if name == "ddqn" else ACT_DIM
    return make_agent(name, OBS_DIM, dim, seed=seed, **SMALL, **kw)


# ---- make_agent ----


def test_make_agent_builds_every_agent_with_defaults():
    for name, cls in AGENTS.items():
        agent = make_agent(name, 8, 3)
        assert isinstance(agent, cls) and agent.name == name
        assert agent.config.hidden_sizes == (400, 300)


def test_make_agent_unknown_name_lists_choices():
    with pytest.raises(ValueError, match="ddqn, ddpg, td3, sac"):
        make_agent("ppo", 8, 3)


def test_make_agent_unknown_hyperparameter_lists_valid_ones():
    with pytest.raises(ValueError, match=r"\['learning_rat'\].*learning_rate"):
        make_agent("ddqn", 8, 7, learning_rat=1e-3)
    with pytest.raises(ValueError, match="actor_lr"):
        make_config("ddpg", lr=1e-3)


def test_make_agent_needs_action_dim_and_accepts_num_actions_alias():
    with pytest.raises(ValueError, match="action_dim"):
        make_agent("ddpg", 8)
    assert make_agent("ddqn", 8, num_actions=7).num_actions == 7
    with pytest.raises(ValueError, match="disagree"):
        make_agent("ddqn", 8, 6, num_actions=7)


@pytest.mark.parametrize("name", list(AGENTS))
def test_hparams_are_json_and_rebuild_the_same_agent(name):
    agent = small_agent(name, seed=3)
    hp = json.loads(json.dumps(agent.hparams()))
    again = make_agent(**hp)
    assert again.config == agent.config and again.seed == 3
    obs = np.ones((2, OBS_DIM), np.float32)
    np.testing.assert_array_equal(again.act(obs, explore=False), agent.act(obs, explore=False))


# ---- polyak_update ----


def test_polyak_update_is_tau_source_plus_one_minus_tau_target():
    torch.manual_seed(0)
    source, target = nn.Linear(4, 3), nn.Linear(4, 3)
    before = [p.detach().clone() for p in target.parameters()]
    polyak_update(target, source, 0.3)
    for t, s, b in zip(target.parameters(), source.parameters(), before, strict=True):
        torch.testing.assert_close(t, 0.3 * s + 0.7 * b, rtol=0, atol=1e-7)
        assert not t.requires_grad or t.grad is None


def test_polyak_update_edges_and_tensor_lists():
    torch.manual_seed(0)
    source, target = [torch.randn(3, 2), torch.randn(5)], [torch.randn(3, 2), torch.randn(5)]
    before = [t.clone() for t in target]
    polyak_update(target, source, 0.0)
    for t, b in zip(target, before, strict=True):
        assert torch.equal(t, b)
    polyak_update(target, source, 1.0)
    for t, s in zip(target, source, strict=True):
        assert torch.equal(t, s)
    with pytest.raises(ValueError, match="tau"):
        polyak_update(target, source, 1.5)
    with pytest.raises(ValueError, match="tensors"):
        polyak_update(target, source[:1], 0.5)


# ---- batches ----


def test_batch_conversion_does_not_copy_float32_arrays(rng, make_batch):
    batch = make_batch(rng, 8, OBS_DIM, ACT_DIM)
    b = to_tensor_batch(batch, discrete=False, device=torch.device("cpu"))
    assert b.obs.data_ptr() == batch.obs.ctypes.data
    assert b.next_obs.data_ptr() == batch.next_obs.ctypes.data
    assert b.action.data_ptr() == batch.action.ctypes.data
    assert b.reward.shape == b.not_done.shape == b.weights.shape == (8,)
    torch.testing.assert_close(b.not_done, torch.from_numpy(1 - batch.done))


def test_batch_with_column_rewards_and_no_weights(rng, make_batch):
    batch = make_batch(rng, 8, OBS_DIM, N_ACTIONS, discrete=True)
    batch.reward, batch.done, batch.weights = batch.reward[:, None], batch.done[:, None].astype(bool), None
    b = to_tensor_batch(batch, discrete=True, device=torch.device("cpu"))
    assert b.reward.shape == b.not_done.shape == (8,) and b.weights is None and b.action.dtype == torch.int64


# ---- state dicts ----


@pytest.mark.parametrize("name", list(AGENTS))
def test_state_dict_round_trip_through_safetensors_is_exact(name, rng, tmp_path, make_batch):
    discrete = name == "ddqn"
    dim = N_ACTIONS if discrete else ACT_DIM
    agent = small_agent(name, seed=1)
    for _ in range(3):
        agent.update(make_batch(rng, 16, OBS_DIM, dim, discrete))
        agent.act(rng.standard_normal((4, OBS_DIM), dtype=np.float32), explore=True)
    state = agent.state_dict()
    assert all(t.is_contiguous() for t in state.values())
    save_file(state, tmp_path / "agent.safetensors")  # refuses shared storage
    other = small_agent(name, seed=99)
    other.load_state_dict(load_file(tmp_path / "agent.safetensors"))

    obs = rng.standard_normal((6, OBS_DIM), dtype=np.float32)
    np.testing.assert_array_equal(other.act(obs, explore=False), agent.act(obs, explore=False))
    np.testing.assert_array_equal(other.act(obs, explore=True), agent.act(obs, explore=True))  # RNG restored
    batch = make_batch(rng, 16, OBS_DIM, dim, discrete)
    a, b = agent.update(batch), other.update(batch)  # optimizer moments and counters restored
    np.testing.assert_array_equal(a["td_errors"], b["td_errors"])
    for k, v in agent.state_dict().items():
        assert torch.equal(v, other.state_dict()[k]), k


@pytest.mark.parametrize("name", list(AGENTS))
def test_state_dict_is_a_snapshot_and_loading_checks_keys(name):
    agent = small_agent(name)
    state = agent.state_dict()
    first = next(iter(state))
    state[first].add_(1.0)  # mutating the snapshot must not touch the agent
    assert not torch.equal(agent.state_dict()[first], state[first])
    with pytest.raises(KeyError, match="missing"):
        agent.load_state_dict({k: v for k, v in state.items() if k != first})
    with pytest.raises(KeyError, match="unexpected"):
        agent.load_state_dict({**state, "bogus.weight": torch.zeros(1)})


@pytest.mark.parametrize("name", list(AGENTS))
def test_policy_state_dict_carries_only_the_acting_network(name):
    learner, actor = small_agent(name, seed=0), small_agent(name, seed=5)
    policy = learner.policy_state_dict()
    prefixes = {k.split(".", 1)[0] for k in policy}
    assert prefixes == ({"q"} if name == "ddqn" else {"actor"})
    actor.load_policy_state_dict(policy)
    obs = np.linspace(-1, 1, 3 * OBS_DIM, dtype=np.float32).reshape(3, OBS_DIM)
    np.testing.assert_array_equal(actor.act(obs, explore=False), learner.act(obs, explore=False))
    with pytest.raises(KeyError):
        actor.load_policy_state_dict({**policy, "critic.net.0.weight": torch.zeros(1)})
