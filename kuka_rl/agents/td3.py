"""Twin Delayed DDPG (Fujimoto, van Hoof & Meger 2018, algorithm 1).

Three changes to DDPG against Q overestimation:
- clipped double Q:        y = r + gamma (1 - d) min_j Q'_j(s', a~)
- target policy smoothing: a~ = clip(mu'(s') + clip(N(0, 0.2^2), -0.5, 0.5), -1, 1)
- delayed updates:         the actor and the targets move once every ``policy_delay`` (2) critic updates.
Optional (ours, off by default): ``actor_smoothing`` sigma > 0 makes the actor ascend E_eps Q_1(s, mu(s) + eps),
eps ~ N(0, sigma^2): an action whose neighbours fail scores low, so the actor prefers the middle of a success region
to its knife-edge (a grasp that a millimetre loses).
Both critics regress onto y (weights w_i from PER scale the loss). The TD error returned for PER is
max_j |y - Q_j| (Fujimoto, Meger & Precup 2020, LAP).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import torch

from kuka_rl.agents.base import (
    BatchLike,
    InputConfig,
    NoisyDeterministicAgent,
    freeze,
    make_adam,
    polyak_update,
    require_at_least,
    require_choice,
    seeded_torch,
    weighted_mean,
)
from kuka_rl.agents.networks import DEFAULT_HIDDEN, DeterministicActor, ResidualActor, TwinQCritic
from kuka_rl.agents.noise import NOISE_KINDS, make_noise


@dataclass
class TD3Config(InputConfig):
    hidden_sizes: tuple[int, ...] = DEFAULT_HIDDEN  # Fujimoto et al. 2018 (and the report's 4.1)
    actor_lr: float = 1e-3  # Fujimoto et al. 2018, appendix C
    critic_lr: float = 1e-3  # Fujimoto et al. 2018
    gamma: float = 0.99
    tau: float = 0.005  # Fujimoto et al. 2018
    policy_delay: int = 2  # Fujimoto et al. 2018
    target_noise: float = 0.2  # target policy smoothing sigma, Fujimoto et al. 2018
    target_noise_clip: float = 0.5  # Fujimoto et al. 2018
    noise: str = "gaussian"  # exploration: "gaussian", "ou" or "none"
    noise_sigma: float = 0.1  # Fujimoto et al. 2018 (the report's DDPG used 1.0)
    actor_smoothing: float = 0.0  # sigma of the actor objective's action noise (ours; 0: Fujimoto et al.'s)
    critic_layer_norm: bool = False  # LayerNorm in the critics (DroQ, Hiraoka et al. 2022); off in Fujimoto et al.
    residual: bool = False  # the actor corrects the scripted controller (networks.ResidualActor; ours)
    # the residual's base is the footprint controller at these columns (footprint_dx, footprint_dy, axis sin2,
    # cos2); kuka_rl.config.agent_kwargs fills them when the features hold the footprint; empty: the plain base
    residual_footprint_columns: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        super().__post_init__()
        require_at_least("policy_delay", self.policy_delay, 1)
        require_at_least("target_noise", self.target_noise, 0.0)
        require_at_least("target_noise_clip", self.target_noise_clip, 0.0)
        require_choice("noise", self.noise, NOISE_KINDS)
        require_at_least("noise_sigma", self.noise_sigma, 0.0)
        require_at_least("actor_smoothing", self.actor_smoothing, 0.0)


class TD3(NoisyDeterministicAgent):
    name = "td3"
    discrete = False
    Config = TD3Config

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        config: TD3Config | None = None,
        seed: int = 0,
        device: str | torch.device = "cpu",
    ) -> None:
        cfg = config or TD3Config()
        super().__init__(obs_dim, action_dim, cfg, seed, device)
        with seeded_torch(seed):
            norm = self._input_norm()  # the residual base reads the raw features: only its correction sees it
            self.actor = DeterministicActor(obs_dim, action_dim, cfg.hidden_sizes, input_norm=norm)
            if cfg.residual:
                self.actor = ResidualActor(self.actor, action_dim, cfg.residual_footprint_columns)
            self.critic = TwinQCritic(obs_dim, action_dim, cfg.hidden_sizes, cfg.critic_layer_norm, input_norm=norm)
        self.actor.to(self.device)
        self.critic.to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = make_adam(self.actor.parameters(), cfg.actor_lr)
        self.critic_opt = make_adam(self.critic.parameters(), cfg.critic_lr)
        self.noise = make_noise(cfg.noise, cfg.noise_sigma, self.rng)
        self._critic_params = list(self.critic.parameters())
        self._online = self._critic_params + list(self.actor.parameters())
        self._target = list(self.critic_target.parameters()) + list(self.actor_target.parameters())

    def update(self, batch: BatchLike) -> dict[str, Any]:
        cfg = self.config
        b = self._batch(batch)

        with torch.no_grad():
            eps = torch.randn(b.action.shape, generator=self.torch_rng, device=self.device)
            eps = (eps * cfg.target_noise).clamp(-cfg.target_noise_clip, cfg.target_noise_clip)
            next_action = (self.actor_target(b.next_obs) + eps).clamp(-1.0, 1.0)
            next_q1, next_q2 = self.critic_target(b.next_obs, next_action)
            y = b.reward + cfg.gamma * b.not_done * torch.minimum(next_q1, next_q2)
        q1, q2 = self.critic(b.obs, b.action)
        td1, td2 = y - q1, y - q2
        critic_loss = weighted_mean(td1.square() + td2.square(), b.weights)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        self.num_updates += 1

        names, values = ["critic_loss", "q_mean"], [critic_loss.detach(), q1.detach().mean()]
        if self.num_updates % cfg.policy_delay == 0:
            freeze(self._critic_params, True)
            actor_loss = self.actor_loss(b.obs)
            self.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_opt.step()
            freeze(self._critic_params, False)
            polyak_update(self._target, self._online, cfg.tau)
            names.append("actor_loss")
            values.append(actor_loss.detach())
        return self._results(names, values, torch.maximum(td1.detach().abs(), td2.detach().abs()))

    def actor_loss(self, obs: torch.Tensor) -> torch.Tensor:
        """-Q_1(s, mu(s)) (Fujimoto et al.: Q_1 only), at a noisy mu(s) when ``actor_smoothing`` > 0."""
        action = self.actor(obs)
        sigma = self.config.actor_smoothing
        if sigma > 0:
            eps = torch.randn(action.shape, generator=self.torch_rng, device=self.device)
            action = (action + sigma * eps).clamp(-1.0, 1.0)
        return -self.critic.q1(obs, action).mean()

    def _saved_modules(self) -> dict[str, torch.nn.Module]:
        return {
            "actor": self.actor,
            "critic": self.critic,
            "actor_target": self.actor_target,
            "critic_target": self.critic_target,
        }

    def _policy_modules(self) -> dict[str, torch.nn.Module]:
        return {"actor": self.actor}

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"actor": self.actor_opt, "critic": self.critic_opt}
