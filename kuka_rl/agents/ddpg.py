"""Deep Deterministic Policy Gradient (Lillicrap et al. 2015), as in the report (section 4.1).

critic:  L = mean_i w_i (y_i - Q(s_i, a_i))^2,   y_i = r_i + gamma (1 - d_i) Q'(s'_i, mu'(s'_i))
actor:   maximise Q(s, mu(s)), i.e. minimise -mean_i Q(s_i, mu(s_i))
targets: theta' <- tau theta + (1 - tau) theta' after every update
acting:  clip(mu(s) + noise, -1, 1), noise N(0, sigma^2) with the report's sigma = 1 (section 3)

w_i are PER importance-sampling weights; they scale the critic loss only (the actor loss is not a
TD error).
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
    require_positive,
    seeded_torch,
    weighted_mean,
)
from kuka_rl.agents.networks import DEFAULT_HIDDEN, DeterministicActor, QCritic
from kuka_rl.agents.noise import NOISE_KINDS, make_noise


@dataclass
class DDPGConfig(InputConfig):
    hidden_sizes: tuple[int, ...] = DEFAULT_HIDDEN  # report 4.1; Lillicrap et al. section 7
    actor_lr: float = 1e-4  # Lillicrap et al. section 7 (the report only says "ADAM")
    critic_lr: float = 1e-3  # Lillicrap et al. section 7
    critic_weight_decay: float = 0.0  # Lillicrap et al. used 1e-2; SB3 and CleanRL use 0
    gamma: float = 0.99  # Lillicrap et al. section 7
    tau: float = 0.005  # Fujimoto et al. 2018 and SB3; Lillicrap et al. used 0.001
    final_init: float | None = 3e-3  # last-layer U(-3e-3, 3e-3), Lillicrap et al. section 7
    noise: str = "gaussian"  # "gaussian" (report section 3), "ou" (Lillicrap et al.) or "none"
    noise_sigma: float = 1.0  # report section 3: pi(s) + N(0, 1); use 0.2 with "ou"

    def __post_init__(self) -> None:
        super().__post_init__()
        require_at_least("critic_weight_decay", self.critic_weight_decay, 0.0)
        require_positive("final_init", self.final_init, allow_none=True)
        require_choice("noise", self.noise, NOISE_KINDS)
        require_at_least("noise_sigma", self.noise_sigma, 0.0)


class DDPG(NoisyDeterministicAgent):
    name = "ddpg"
    discrete = False
    Config = DDPGConfig

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        config: DDPGConfig | None = None,
        seed: int = 0,
        device: str | torch.device = "cpu",
    ) -> None:
        cfg = config or DDPGConfig()
        super().__init__(obs_dim, action_dim, cfg, seed, device)
        with seeded_torch(seed):
            norm = self._input_norm()
            self.actor = DeterministicActor(obs_dim, action_dim, cfg.hidden_sizes, cfg.final_init, input_norm=norm)
            self.critic = QCritic(obs_dim, action_dim, cfg.hidden_sizes, cfg.final_init, input_norm=norm)
        self.actor.to(self.device)
        self.critic.to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = make_adam(self.actor.parameters(), cfg.actor_lr)
        self.critic_opt = make_adam(self.critic.parameters(), cfg.critic_lr, cfg.critic_weight_decay)
        self.noise = make_noise(cfg.noise, cfg.noise_sigma, self.rng)
        self._critic_params = list(self.critic.parameters())
        self._online = self._critic_params + list(self.actor.parameters())
        self._target = list(self.critic_target.parameters()) + list(self.actor_target.parameters())

    def update(self, batch: BatchLike) -> dict[str, Any]:
        cfg = self.config
        b = self._batch(batch)

        # Critic: regress Q(s, a) onto the one-step target of the target networks.
        with torch.no_grad():
            next_q = self.critic_target(b.next_obs, self.actor_target(b.next_obs))
            y = b.reward + cfg.gamma * b.not_done * next_q
        q = self.critic(b.obs, b.action)
        td = y - q
        critic_loss = weighted_mean(td.square(), b.weights)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        # Actor: deterministic policy gradient through the (frozen) critic.
        freeze(self._critic_params, True)
        actor_loss = -self.critic(b.obs, self.actor(b.obs)).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        freeze(self._critic_params, False)

        polyak_update(self._target, self._online, cfg.tau)
        self.num_updates += 1
        return self._results(
            ("critic_loss", "actor_loss", "q_mean"),
            (critic_loss.detach(), actor_loss.detach(), q.detach().mean()),
            td.detach().abs(),
        )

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
