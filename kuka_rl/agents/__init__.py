"""Agents: Double DQN (discrete), DDPG, TD3 and SAC (continuous), behind one interface (``Agent``).

Usage::

    agent = make_agent("ddpg", obs_dim=8, action_dim=3, seed=0, noise_sigma=0.5)
    action = agent.act(obs, explore=True)  # float32 in [-1, 1]^3
    info = agent.update(batch)  # float losses + info["td_errors"] (numpy) for PER
"""

from __future__ import annotations

import dataclasses
from typing import Any

import torch

from kuka_rl.agents.base import Agent, Batch, BatchLike, polyak_update
from kuka_rl.agents.ddpg import DDPG, DDPGConfig
from kuka_rl.agents.ddqn import DDQN, DDQNConfig
from kuka_rl.agents.noise import GaussianNoise, OrnsteinUhlenbeckNoise
from kuka_rl.agents.sac import SAC, SACConfig
from kuka_rl.agents.td3 import TD3, TD3Config

AGENTS: dict[str, type[Agent]] = {"ddqn": DDQN, "ddpg": DDPG, "td3": TD3, "sac": SAC}

__all__ = [
    "AGENTS",
    "Agent",
    "Batch",
    "BatchLike",
    "DDPG",
    "DDPGConfig",
    "DDQN",
    "DDQNConfig",
    "GaussianNoise",
    "OrnsteinUhlenbeckNoise",
    "SAC",
    "SACConfig",
    "TD3",
    "TD3Config",
    "make_agent",
    "make_config",
    "polyak_update",
]


def make_config(name: str, **hyperparams: Any) -> Any:
    """The config dataclass of agent ``name`` with ``hyperparams`` overriding its defaults.

    Raises ValueError naming the valid choices for an unknown agent or hyperparameter. Lists are
    accepted where the config holds tuples (YAML has no tuples).
    """
    cls = _agent_class(name).Config
    fields = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(hyperparams) - fields)
    if unknown:
        raise ValueError(f"unknown hyperparameter(s) {unknown} for {name!r}; valid: {', '.join(sorted(fields))}")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in hyperparams.items()}
    return cls(**values)


def make_agent(
    name: str,
    obs_dim: int,
    action_dim: int | None = None,
    *,
    num_actions: int | None = None,
    seed: int = 0,
    device: str | torch.device = "cpu",
    **hyperparams: Any,
) -> Agent:
    """Builds agent ``name`` ("ddqn", "ddpg", "td3" or "sac").

    ``action_dim`` is the action vector's size for continuous agents and the number of actions for
    "ddqn" (``num_actions`` is an alias). ``Agent.hparams()`` output can be passed back as keywords.
    """
    cls = _agent_class(name)
    if num_actions is not None:
        if action_dim is not None and action_dim != num_actions:
            raise ValueError(f"action_dim={action_dim} and num_actions={num_actions} disagree")
        action_dim = num_actions
    if action_dim is None:
        raise ValueError(f"{name!r} needs action_dim (or num_actions for a discrete agent)")
    config = make_config(name, **hyperparams)
    return cls(int(obs_dim), int(action_dim), config, seed=seed, device=device)


def _agent_class(name: str) -> type[Agent]:
    try:
        return AGENTS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown agent {name!r}; valid: {', '.join(AGENTS)}") from None
