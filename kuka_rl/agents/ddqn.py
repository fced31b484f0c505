"""Double DQN (van Hasselt, Guez & Silver 2015), the report's discrete-action baseline (section 2).

target:  y = r + gamma (1 - d) Q_target(s', argmax_a Q_online(s', a))
         the online network picks the action, the target network values it: this decoupling removes
         DQN's overestimation bias (van Hasselt et al. 2015, eq. 4).
loss:    mean_i w_i huber(y_i - Q(s_i, a_i)) (or squared error); w_i are PER weights.
targets: every ``target_update_interval`` updates, theta' <- tau theta + (1 - tau) theta'
         (tau = 1: the hard copy of Mnih et al. 2015).
acting:  epsilon-greedy, epsilon decaying linearly from eps_start to eps_end over eps_decay_steps
         exploring steps (each row of a batched ``act(explore=True)`` counts as one step).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from kuka_rl.agents.base import (
    Agent,
    BatchLike,
    InputConfig,
    make_adam,
    polyak_update,
    require_at_least,
    require_choice,
    require_positive,
    require_range,
    seeded_torch,
    weighted_mean,
)
from kuka_rl.agents.networks import DEFAULT_HIDDEN, DiscreteQNetwork

LOSSES = ("huber", "mse")


@dataclass
class DDQNConfig(InputConfig):
    hidden_sizes: tuple[int, ...] = DEFAULT_HIDDEN  # report 4.1 sizes, so DDQN and DDPG are comparable
    learning_rate: float = 1e-4  # SB3 DQN default (the report gives none)
    gamma: float = 0.99
    loss: str = "huber"  # Huber = DQN's error clipping (Mnih et al. 2015); or "mse"
    huber_delta: float = 1.0
    target_update_interval: int = 1000  # updates between target syncs (SB3 counts env steps: 10,000)
    tau: float = 1.0  # 1.0 = hard copy (van Hasselt et al. 2015); < 1 = Polyak at each sync
    eps_start: float = 1.0  # Mnih et al. 2015
    eps_end: float = 0.05  # SB3 / CleanRL
    eps_decay_steps: int = 10_000
    max_grad_norm: float | None = 10.0  # SB3 DQN default; None disables clipping

    def __post_init__(self) -> None:
        super().__post_init__()
        require_choice("loss", self.loss, LOSSES)
        require_positive("huber_delta", self.huber_delta)
        require_at_least("target_update_interval", self.target_update_interval, 1)
        require_range("eps_start", self.eps_start, 0.0, 1.0)
        require_range("eps_end", self.eps_end, 0.0, 1.0)
        require_at_least("eps_decay_steps", self.eps_decay_steps, 0)
        require_positive("max_grad_norm", self.max_grad_norm, allow_none=True)


class DDQN(Agent):
    name = "ddqn"
    discrete = True
    Config = DDQNConfig
    counters = ("num_updates", "explore_steps")

    def __init__(
        self,
        obs_dim: int,
        num_actions: int,
        config: DDQNConfig | None = None,
        seed: int = 0,
        device: str | torch.device = "cpu",
    ) -> None:
        cfg = config or DDQNConfig()
        super().__init__(obs_dim, num_actions, cfg, seed, device)
        self.num_actions = int(num_actions)
        with seeded_torch(seed):
            self.q = DiscreteQNetwork(obs_dim, num_actions, cfg.hidden_sizes, self._input_norm()).to(self.device)
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.opt = make_adam(self.q.parameters(), cfg.learning_rate)
        self._online = list(self.q.parameters())
        self._target = list(self.q_target.parameters())
        self.explore_steps = 0

    @property
    def epsilon(self) -> float:
        cfg = self.config
        frac = min(1.0, self.explore_steps / cfg.eps_decay_steps) if cfg.eps_decay_steps > 0 else 1.0
        return cfg.eps_start + frac * (cfg.eps_end - cfg.eps_start)

    @torch.no_grad()
    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        x, single = self._obs_tensor(obs)
        action = self.q(x).argmax(dim=1).cpu().numpy()
        if explore:
            n = len(action)
            random = self.rng.random(n) < self.epsilon
            action = np.where(random, self.rng.integers(self.num_actions, size=n), action)
            self.explore_steps += n
        return action[0] if single else action

    def update(self, batch: BatchLike) -> dict[str, Any]:
        cfg = self.config
        b = self._batch(batch)

        with torch.no_grad():
            next_action = self.q(b.next_obs).argmax(dim=1, keepdim=True)  # online net selects ...
            next_q = self.q_target(b.next_obs).gather(1, next_action).squeeze(1)  # ... target evaluates
            y = b.reward + cfg.gamma * b.not_done * next_q
        q = self.q(b.obs).gather(1, b.action.reshape(-1, 1)).squeeze(1)
        td = y - q
        if cfg.loss == "huber":
            per_sample = F.huber_loss(q, y, reduction="none", delta=cfg.huber_delta)
        else:
            per_sample = td.square()
        loss = weighted_mean(per_sample, b.weights)

        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(self._online, cfg.max_grad_norm)
        self.opt.step()

        self.num_updates += 1
        if self.num_updates % cfg.target_update_interval == 0:
            polyak_update(self._target, self._online, cfg.tau)
        return self._results(("loss", "q_mean"), (loss.detach(), q.detach().mean()), td.detach().abs())

    def _saved_modules(self) -> dict[str, torch.nn.Module]:
        return {"q": self.q, "q_target": self.q_target}

    def _policy_modules(self) -> dict[str, torch.nn.Module]:
        return {"q": self.q}

    def _optimizers(self) -> dict[str, torch.optim.Optimizer]:
        return {"q": self.opt}
