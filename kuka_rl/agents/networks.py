"""Neural networks shared by the agents.

All networks are plain MLPs with ReLU hidden activations. The default hidden sizes, [400, 300], are the
report's (section 4.1, taken from Lillicrap et al. 2015, "Continuous control with deep reinforcement
learning", section 7); every agent uses them by default so that the algorithms are compared at equal size.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

DEFAULT_HIDDEN: tuple[int, ...] = (400, 300)

# log(2), used by the numerically stable log|d tanh(u)/du| below.
_LOG2 = 0.6931471805599453


def mlp(
    in_dim: int,
    hidden_sizes: Sequence[int],
    out_dim: int | None,
    activation: type[nn.Module] = nn.ReLU,
    final_init: float | None = None,
    layer_norm: bool = False,
) -> nn.Sequential:
    """Linear -> activation stack. ``out_dim=None`` ends with the last hidden activation (a trunk).

    ``final_init`` draws the last layer's weights and biases from U(-final_init, final_init), the
    initialisation Lillicrap et al. (2015, section 7) use so that initial outputs are near zero.
    ``layer_norm``: Linear -> LayerNorm -> activation, the critic of DroQ (Hiraoka et al. 2022) and
    Ball et al. (2023), which keeps Q estimates bounded at high update-to-data ratios.
    """
    layers: list[nn.Module] = []
    last = in_dim
    for size in hidden_sizes:
        layers += [nn.Linear(last, size), *([nn.LayerNorm(size)] if layer_norm else []), activation()]
        last = size
    if out_dim is not None:
        head = nn.Linear(last, out_dim)
        if final_init is not None:
            nn.init.uniform_(head.weight, -final_init, final_init)
            nn.init.uniform_(head.bias, -final_init, final_init)
        layers.append(head)
    return nn.Sequential(*layers)


class InputNormalization(nn.Module):
    """x -> (x - shift) / scale on the observation: inputs of order 1 for features in centimetres
    (kuka_rl.task.FEATURE_NORMALIZATION). Its buffers travel with the weights: a learner and an actor that
    disagree on it see different keys, and the actor rejects the weights instead of acting on other inputs."""

    def __init__(self, shift: Sequence[float], scale: Sequence[float]) -> None:
        super().__init__()
        shift_t = torch.as_tensor(tuple(shift), dtype=torch.float32)
        scale_t = torch.as_tensor(tuple(scale), dtype=torch.float32)
        if shift_t.shape != scale_t.shape or shift_t.ndim != 1:
            raise ValueError(f"input_shift ({len(shift)}) and input_scale ({len(scale)}) need one value per feature")
        if not (torch.isfinite(shift_t).all() and torch.isfinite(scale_t).all() and (scale_t > 0).all()):
            raise ValueError("input_shift must be finite and input_scale finite and > 0")
        self.register_buffer("shift", shift_t)
        self.register_buffer("inv_scale", 1.0 / scale_t)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return (obs - self.shift) * self.inv_scale


def input_normalization(obs_dim: int, shift: Sequence[float] = (), scale: Sequence[float] = ()) -> nn.Module:
    """`InputNormalization`, or the identity when both are empty (every agent's default)."""
    if not shift and not scale:
        return nn.Identity()
    if len(shift) != obs_dim or len(scale) != obs_dim:
        raise ValueError(f"input_shift and input_scale need {obs_dim} values (the observation), got "
                         f"{len(shift)} and {len(scale)}")
    return InputNormalization(shift, scale)


class DeterministicActor(nn.Module):
    """mu(s) = tanh(MLP(s)): a deterministic policy with actions in [-1, 1]^act_dim (DDPG, TD3)."""

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        hidden_sizes: Sequence[int] = DEFAULT_HIDDEN,
        final_init: float | None = None,
        input_norm: nn.Module | None = None,
    ) -> None:
        super().__init__()
        self.input_norm = input_norm or nn.Identity()
        self.net = mlp(obs_dim, hidden_sizes, action_dim, final_init=final_init)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(self.input_norm(obs)))


class ResidualActor(nn.Module):
    """a(s) = clip(scripted(s) + mu(s)): the actor learns a correction to the scripted controller
    (kuka_rl/envs/scripted.py), residual RL as in Johannink et al. 2019 and Silver et al. 2018. It starts
    near the controller's precise centring and learns what the controller lacks on top. The plain base reads
    the feature observation's object_dx/dy columns (first in every layout, kuka_rl.task) and does not turn;
    with ``footprint_columns`` (the observation's footprint_dx, footprint_dy, footprint_axis_sin2,
    footprint_axis_cos2) it is the footprint controller the burn-in plays: centre on the footprint, turn the
    short way square to its long side. 3 action dims (dx, dy, da) with the height hack, 4 (dx, dy, dz, da)
    without, where the base descends at full speed. The clip passes gradients straight through, so a
    correction that pushes past the bound is still pulled back."""

    def __init__(self, actor: nn.Module, action_dim: int, footprint_columns: Sequence[int] = ()) -> None:
        super().__init__()
        if action_dim not in (3, 4):
            raise ValueError(f"a residual actor needs the continuous grasp actions (3 or 4 dims), got {action_dim}")
        if footprint_columns and (len(footprint_columns) != 4 or min(footprint_columns) < 0):
            raise ValueError("footprint_columns takes the 4 column indices of footprint_dx, footprint_dy, "
                             f"footprint_axis_sin2, footprint_axis_cos2, got {tuple(footprint_columns)}")
        from kuka_rl.task import BASE_FEATURES, DA, DV  # the task spec: no simulator

        self.actor = actor
        self.footprint = tuple(int(c) for c in footprint_columns)
        plain = BASE_FEATURES.index("object_dx"), BASE_FEATURES.index("object_dy")
        self.dx, self.dy = self.footprint[:2] if self.footprint else plain
        self.inv_dv, self.inv_da, self.descend = 1.0 / DV, 1.0 / DA, action_dim == 4

    def base(self, obs: torch.Tensor) -> torch.Tensor:
        xy = (obs[:, [self.dx, self.dy]] * self.inv_dv).clamp(-1.0, 1.0)
        turn = torch.zeros(obs.shape[0], 1, dtype=obs.dtype, device=obs.device)
        if self.footprint:  # the axis features hold 2 (axis - gripper yaw); the target is a quarter turn past it
            sin2, cos2 = obs[:, self.footprint[2]], obs[:, self.footprint[3]]
            turn = (-(torch.atan2(-sin2, -cos2) / 2) * self.inv_da).clamp(-1.0, 1.0).unsqueeze(1)
        parts = [xy, torch.full_like(turn, -1.0), turn] if self.descend else [xy, turn]
        return torch.cat(parts, dim=1)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        raw = self.base(obs) + self.actor(obs)
        return raw + (raw.clamp(-1.0, 1.0) - raw).detach()


class QCritic(nn.Module):
    """Q(s, a) = MLP([s, a]) -> shape (batch,).

    The action joins the state at the input, as in Stable-Baselines3 and Fujimoto et al. (2018);
    Lillicrap et al. fed it to the second layer. The report (section 4.1) does not say which.
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        hidden_sizes: Sequence[int] = DEFAULT_HIDDEN,
        final_init: float | None = None,
        layer_norm: bool = False,
        input_norm: nn.Module | None = None,
    ) -> None:
        super().__init__()
        self.input_norm = input_norm or nn.Identity()
        self.net = mlp(obs_dim + action_dim, hidden_sizes, 1, final_init=final_init, layer_norm=layer_norm)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([self.input_norm(obs), action], dim=-1)).squeeze(-1)


class TwinQCritic(nn.Module):
    """Two independent Q networks (clipped double-Q of TD3 and SAC)."""

    def __init__(self, obs_dim: int, action_dim: int, hidden_sizes: Sequence[int] = DEFAULT_HIDDEN,
                 layer_norm: bool = False, input_norm: nn.Module | None = None) -> None:
        super().__init__()
        self.q1 = QCritic(obs_dim, action_dim, hidden_sizes, layer_norm=layer_norm, input_norm=input_norm)
        self.q2 = QCritic(obs_dim, action_dim, hidden_sizes, layer_norm=layer_norm, input_norm=input_norm)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.q1(obs, action), self.q2(obs, action)


class DiscreteQNetwork(nn.Module):
    """Q(s, .) = MLP(s) -> shape (batch, num_actions) (Double DQN)."""

    def __init__(self, obs_dim: int, num_actions: int, hidden_sizes: Sequence[int] = DEFAULT_HIDDEN,
                 input_norm: nn.Module | None = None) -> None:
        super().__init__()
        self.input_norm = input_norm or nn.Identity()
        self.net = mlp(obs_dim, hidden_sizes, num_actions)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(self.input_norm(obs))


class TanhGaussianActor(nn.Module):
    """SAC policy: a = tanh(u), u ~ N(mean(s), std(s)^2) (Haarnoja et al. 2018, appendix C).

    log_std is clamped to [log_std_min, log_std_max] (-20, 2 in the authors' code) for stability.
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        hidden_sizes: Sequence[int] = DEFAULT_HIDDEN,
        log_std_min: float = -20.0,
        log_std_max: float = 2.0,
        input_norm: nn.Module | None = None,
    ) -> None:
        super().__init__()
        self.input_norm = input_norm or nn.Identity()
        self.trunk = mlp(obs_dim, hidden_sizes, None)
        last = hidden_sizes[-1] if len(hidden_sizes) else obs_dim
        self.mean = nn.Linear(last, action_dim)
        self.log_std = nn.Linear(last, action_dim)
        self.log_std_min = log_std_min
        self.log_std_max = log_std_max

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Returns (mean, log_std) of the pre-squash Gaussian."""
        h = self.trunk(self.input_norm(obs))
        log_std = self.log_std(h).clamp(self.log_std_min, self.log_std_max)
        return self.mean(h), log_std

    def deterministic(self, obs: torch.Tensor) -> torch.Tensor:
        """tanh(mean): the action used for evaluation."""
        return torch.tanh(self.forward(obs)[0])

    def sample(self, obs: torch.Tensor, generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised sample a = tanh(mean + std * eps) and its log-probability, shape (batch,).

        log pi(a|s) = log N(u) - sum log(1 - tanh(u)^2), with the stable form
        log(1 - tanh(u)^2) = 2 (log 2 - u - softplus(-2u)) (Haarnoja et al. 2018, eq. 21).
        """
        mean, log_std = self.forward(obs)
        eps = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
        u = mean + log_std.exp() * eps
        # log N(u; mean, std) = -eps^2/2 - log_std - log(2 pi)/2, summed over action dims.
        log_prob = (-0.5 * eps.pow(2) - log_std - 0.9189385332046727).sum(-1)
        log_prob = log_prob - (2.0 * (_LOG2 - u - nn.functional.softplus(-2.0 * u))).sum(-1)
        return torch.tanh(u), log_prob
