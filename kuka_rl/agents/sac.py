"""Soft Actor-Critic with automatic entropy tuning (Haarnoja et al. 2018, "SAC: Algorithms and
Applications", algorithm 1).

critic:  y = r + gamma (1 - d) [min_j Q'_j(s', a') - alpha log pi(a'|s')],  a' ~ pi(.|s')
         both critics regress onto y (weights w_i from PER scale the loss)
actor:   minimise mean [alpha log pi(a|s) - min_j Q_j(s, a)],  a = tanh(mean + std eps) (reparameterised)
alpha:   minimise -log_alpha (log pi(a|s) + target_entropy), target_entropy = -act_dim (section 5)
targets: Polyak with tau = 0.005 after every update.
The TD error returned for PER is max_j |y - Q_j| (as in TD3).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from kuka_rl.agents.base import (
    Agent,
    BatchLike,
    InputConfig,
    freeze,
    make_adam,
    polyak_update,
    require_positive,
    seeded_torch,
    weighted_mean,
)
from kuka_rl.agents.networks import DEFAULT_HIDDEN, TanhGaussianActor, TwinQCritic


@dataclass
class SACConfig(InputConfig):
    hidden_sizes: tuple[int, ...] = DEFAULT_HIDDEN  # Haarnoja et al. used [256, 256]; [400, 300] to compare
    actor_lr: float = 3e-4  # Haarnoja et al. 2018, table 1
    critic_lr: float = 3e-4  # Haarnoja et al. 2018
    alpha_lr: float = 3e-4  # Haarnoja et al. 2018
    gamma: float = 0.99
    tau: float = 0.005  # Haarnoja et al. 2018
    init_alpha: float = 1.0  # SB3 "auto" starts at 1.0
    autotune: bool = True  # False keeps alpha = init_alpha
    target_entropy: float | None = None  # None = -act_dim (Haarnoja et al. 2018, section 5)
    log_std_min: float = -20.0  # the authors' code
    log_std_max: float = 2.0
    critic_layer_norm: bool = False  # LayerNorm in the critics (DroQ, Hiraoka et al. 2022); off in Haarnoja et al.

    def __post_init__(self) -> None:
        super().__post_init__()
        require_positive("init_alpha", self.init_alpha)
        if not self.log_std_min < self.log_std_max:
            raise ValueError(f"log_std_min must be < log_std_max, got {self.log_std_min!r} and {self.log_std_max!r}")


class SAC(Agent):
    name = "sac"
    discrete = False
    Config = SACConfig

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        config: SACConfig | None = None,
        seed: int = 0,
        device: str | torch.device = "cpu",
    ) -> None:
        cfg = config or SACConfig()
        super().__init__(obs_dim, action_dim, cfg, seed, device)
        with seeded_torch(seed):
            norm = self._input_norm()
            self.actor = TanhGaussianActor(obs_dim, action_dim, cfg.hidden_sizes, cfg.log_std_min, cfg.log_std_max,
                                           input_norm=norm)
            self.critic = TwinQCritic(obs_dim, action_dim, cfg.hidden_sizes, cfg.critic_layer_norm, input_norm=norm)
        self.actor.to(self.device)
        self.critic.to(self.device)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = make_adam(self.actor.parameters(), cfg.actor_lr)
        self.critic_opt = make_adam(self.critic.parameters(), cfg.critic_lr)
        self.log_alpha = torch.tensor(math.log(cfg.init_alpha), device=self.device, requires_grad=cfg.autotune)
        self.alpha_opt = make_adam([self.log_alpha], cfg.alpha_lr)
        self.target_entropy = float(-action_dim if cfg.target_entropy is None else cfg.target_entropy)
        self._critic_params = list(self.critic.parameters())
        self._target = list(self.critic_target.parameters())

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    @torch.no_grad()
    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        x, single = self._obs_tensor(obs)
        if explore:
            action = self.actor.sample(x, self.torch_rng)[0]
        else:
            action = self.actor.deterministic(x)
        action = action.cpu().numpy()
        return action[0] if single else action

    def update(self, batch: BatchLike) -> dict[str, Any]:
        cfg = self.config
        b = self._batch(batch)
        alpha = self.log_alpha.detach().exp()

        with torch.no_grad():
            next_action, next_logp = self.actor.sample(b.next_obs, self.torch_rng)
            next_q1, next_q2 = self.critic_target(b.next_obs, next_action)
            soft_v = torch.minimum(next_q1, next_q2) - alpha * next_logp
            y = b.reward + cfg.gamma * b.not_done * soft_v
        q1, q2 = self.critic(b.obs, b.action)
        td1, td2 = y - q1, y - q2
        critic_loss = weighted_mean(td1.square() + td2.square(), b.weights)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        freeze(self._critic_params, True)
        action, logp = self.actor.sample(b.obs, self.torch_rng)
        q_pi = torch.minimum(*self.critic(b.obs, action))
        actor_loss = (alpha * logp - q_pi).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        freeze(self._critic_params, False)

        names = ["critic_loss", "actor_loss", "q_mean", "alpha", "entropy"]
        values = [critic_loss.detach(), actor_loss.detach(), q1.detach().mean(), alpha, -logp.detach().mean()]
        if cfg.autotune:
            alpha_loss = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
            self.alpha_opt.zero_grad(set_to_none=True)
            alpha_loss.backward()
            self.alpha_opt.step()
            names.append("alpha_loss")
            values.append(alpha_loss.detach())

        polyak_update(self._target, self._critic_params, cfg.tau)
        self.num_updates += 1
        return self._results(names, values, torch.maximum(td1.detach().abs(), td2.detach().abs()))

    def _saved_modules(self) -> dict[str, torch.nn.Module]:
        return {"actor": self.actor, "critic": self.critic, "critic_target": self.critic_target}

    def _policy_modules(self) -> dict[str, torch.nn.Module]:
        return {"actor": self.actor}

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"actor": self.actor_opt, "critic": self.critic_opt, "alpha": self.alpha_opt}

    def _extra_tensors(self) -> dict[str, torch.Tensor]:
        return {"log_alpha": self.log_alpha}
