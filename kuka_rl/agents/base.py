"""The interface every agent implements, and the helpers the agents share.

An agent owns its networks, optimizers and random generators. The replay buffer hands it a batch of
numpy arrays; ``update`` returns the losses and the per-sample |TD error| that prioritized replay
(Schaul et al. 2016; report section 4.2) needs to refresh priorities. Weights travel as flat
``name -> tensor`` dicts so that they can be written with safetensors: unlike pickle, loading a checkpoint
or a ``/policy_weights`` message (docs/interfaces.md) runs no code.
"""

from __future__ import annotations

import contextlib
import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator, Sequence
from typing import Any, ClassVar, NamedTuple, Protocol

import numpy as np
import torch
from torch import nn

from kuka_rl.agents.networks import input_normalization
from kuka_rl.agents.noise import ActionNoise


class BatchLike(Protocol):
    """What ``Agent.update`` reads: numpy arrays with the batch on axis 0.

    ``weights`` are the importance-sampling weights of prioritized replay; ``None`` (or absent) means
    uniform replay, the same as all ones.
    """

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    done: np.ndarray


@dataclasses.dataclass
class Batch:
    """A plain batch of transitions; any object with these fields works (see ``BatchLike``)."""

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    done: np.ndarray
    weights: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.obs)


class TensorBatch(NamedTuple):
    obs: torch.Tensor
    action: torch.Tensor
    reward: torch.Tensor  # (B,)
    next_obs: torch.Tensor
    not_done: torch.Tensor  # (B,) 1 - done
    weights: torch.Tensor | None  # (B,) or None


def _as_tensor(x: np.ndarray, dtype: torch.dtype, device: torch.device) -> torch.Tensor:
    """numpy -> torch without a copy when dtype and device already match."""
    if isinstance(x, np.ndarray):
        t = torch.from_numpy(x if x.flags.writeable else x.copy())
    else:
        t = torch.as_tensor(x)
    return t.to(dtype=dtype, device=device)


def to_tensor_batch(batch: BatchLike, discrete: bool, device: torch.device) -> TensorBatch:
    """Converts a numpy batch; reward, done and weights are flattened to shape (B,)."""
    f32 = torch.float32
    weights = getattr(batch, "weights", None)
    done = _as_tensor(batch.done, f32, device).reshape(-1)
    return TensorBatch(
        obs=_as_tensor(batch.obs, f32, device),
        action=_as_tensor(batch.action, torch.int64 if discrete else f32, device),
        reward=_as_tensor(batch.reward, f32, device).reshape(-1),
        next_obs=_as_tensor(batch.next_obs, f32, device),
        not_done=1.0 - done,
        weights=None if weights is None else _as_tensor(weights, f32, device).reshape(-1),
    )


def weighted_mean(per_sample: torch.Tensor, weights: torch.Tensor | None) -> torch.Tensor:
    """mean_i w_i l_i: PER's importance-sampling correction (Schaul et al. 2016, algorithm 1)."""
    if weights is None:
        return per_sample.mean()
    return (weights * per_sample).mean()


@torch.no_grad()
def polyak_update(
    target: nn.Module | Sequence[torch.Tensor],
    source: nn.Module | Sequence[torch.Tensor],
    tau: float,
) -> None:
    """In place: target <- tau * source + (1 - tau) * target (Lillicrap et al. 2015, algorithm 1).

    One fused ``_foreach_lerp_`` over all parameters instead of a Python loop of two ops each
    (Stable-Baselines3's ``polyak_update``). Buffers of modules are copied, as Stable-Baselines3 does.
    """
    if not 0.0 <= tau <= 1.0:
        raise ValueError(f"tau must be in [0, 1], got {tau}")
    if isinstance(target, nn.Module) != isinstance(source, nn.Module):
        raise TypeError("target and source must both be modules or both be tensor sequences")
    if isinstance(target, nn.Module):
        for tb, sb in zip(target.buffers(), source.buffers(), strict=True):
            tb.copy_(sb)
        target, source = list(target.parameters()), list(source.parameters())
    target, source = list(target), list(source)
    if len(target) != len(source):
        raise ValueError(f"{len(target)} target tensors but {len(source)} source tensors")
    if tau == 1.0:
        torch._foreach_copy_(target, source)
    elif tau > 0.0:
        torch._foreach_lerp_(target, source, tau)


def make_adam(params: Iterable[torch.Tensor], lr: float, weight_decay: float = 0.0) -> torch.optim.Adam:
    """Adam (Kingma & Ba 2015), the report's optimizer (section 4.1).

    ``fused=True`` (one kernel for all parameters, CPU and CUDA) measured ~5 % more DDPG updates/s
    than the default per-parameter loop on one CPU thread.
    """
    return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay, fused=True)


@contextlib.contextmanager
def seeded_torch(seed: int) -> Iterator[None]:
    """Deterministic network initialisation without touching the caller's global torch RNG."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield


def freeze(params: Sequence[torch.Tensor], frozen: bool) -> None:
    """Switches requires_grad: the actor loss then skips the critic's weight gradients (cheaper)."""
    for p in params:
        p.requires_grad_(not frozen)


# ---- flat, safetensors-compatible state -------------------------------------------------------


def _snapshot(t: torch.Tensor) -> torch.Tensor:
    """A detached, contiguous copy: no storage shared with the live tensor or with other entries."""
    return t.detach().clone().contiguous()


def flatten_optimizer(prefix: str, opt: torch.optim.Optimizer) -> dict[str, torch.Tensor]:
    """``{prefix}.{param_index}.{key}`` -> tensor for the per-parameter state (Adam: step, moments).

    Hyper-parameters (lr, betas) are not stored: they come from the agent's config.
    """
    out: dict[str, torch.Tensor] = {}
    for idx, state in opt.state_dict()["state"].items():
        for key, value in state.items():
            out[f"{prefix}.{idx}.{key}"] = _snapshot(value) if torch.is_tensor(value) else torch.tensor(value)
    return out


def load_flat_optimizer(prefix: str, opt: torch.optim.Optimizer, flat: dict[str, torch.Tensor]) -> None:
    """Inverse of ``flatten_optimizer``; keeps the optimizer's current param_groups."""
    state: dict[int, dict[str, torch.Tensor]] = {}
    for name, value in flat.items():
        if name.startswith(prefix + "."):
            idx, key = name[len(prefix) + 1 :].split(".", 1)
            state.setdefault(int(idx), {})[key] = value.clone()
    opt.load_state_dict({"state": state, "param_groups": opt.state_dict()["param_groups"]})


def numpy_rng_to_tensor(rng: np.random.Generator) -> torch.Tensor:
    """Encodes a PCG64 generator's state as uint8 bytes (safetensors has no big ints)."""
    st = rng.bit_generator.state
    if st["bit_generator"] != "PCG64":
        raise ValueError(f"only PCG64 generators are supported, got {st['bit_generator']}")
    raw = (
        st["state"]["state"].to_bytes(16, "little")
        + st["state"]["inc"].to_bytes(16, "little")
        + int(st["has_uint32"]).to_bytes(1, "little")
        + int(st["uinteger"]).to_bytes(4, "little")
    )
    return torch.frombuffer(bytearray(raw), dtype=torch.uint8).clone()


def numpy_rng_from_tensor(rng: np.random.Generator, t: torch.Tensor) -> None:
    raw = bytes(t.to(torch.uint8).tolist())
    rng.bit_generator.state = {
        "bit_generator": "PCG64",
        "state": {"state": int.from_bytes(raw[:16], "little"), "inc": int.from_bytes(raw[16:32], "little")},
        "has_uint32": raw[32],
        "uinteger": int.from_bytes(raw[33:37], "little"),
    }


@dataclasses.dataclass
class InputConfig:
    """The observation normalization every agent config carries (networks.InputNormalization); empty = none.
    ``learner_node.normalize_features`` fills it from kuka_rl.task.FEATURE_NORMALIZATION
    (kuka_rl.config.agent_kwargs)."""

    input_shift: tuple[float, ...] = ()
    input_scale: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        """Subclasses check their ranges here, so a bad value is refused when the config is loaded
        (kuka_rl.config validates agent_params through make_config), not at the first gradient step."""
        for name in ("gamma", "tau"):
            if hasattr(self, name):
                require_range(name, getattr(self, name), 0.0, 1.0)
        for field in dataclasses.fields(self):
            if field.name.endswith(("_lr", "learning_rate")):
                require_positive(field.name, getattr(self, field.name))


def require_range(name: str, value: float, low: float, high: float) -> None:
    """Raises ValueError unless low <= value <= high."""
    if not low <= value <= high:
        raise ValueError(f"{name} must lie in [{low:g}, {high:g}], got {value!r}")


def require_positive(name: str, value: float | None, allow_none: bool = False) -> None:
    """Raises ValueError unless value > 0 (or is None where None means off)."""
    if value is None and allow_none:
        return
    if value is None or not value > 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")


def require_at_least(name: str, value: float, low: float) -> None:
    """Raises ValueError unless value >= low."""
    if not value >= low:
        raise ValueError(f"{name} must be >= {low:g}, got {value!r}")


def require_choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    """Raises ValueError naming the valid choices."""
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}; valid: {', '.join(choices)}")


class Agent(ABC):
    """Common interface of DDQN, DDPG, TD3 and SAC.

    Subclasses build their networks in ``__init__`` and declare what to save through
    ``_saved_modules`` (name -> module), ``_policy_modules`` (what an actor needs to act),
    ``_optimizers`` and ``_extra_tensors``. Integer attributes listed in ``counters`` are saved too.
    """

    name: ClassVar[str]
    discrete: ClassVar[bool]
    Config: ClassVar[type]
    counters: ClassVar[tuple[str, ...]] = ("num_updates",)

    def __init__(self, obs_dim: int, action_dim: int, config: Any, seed: int, device: str | torch.device):
        if obs_dim < 1 or action_dim < 1:
            raise ValueError(f"obs_dim and action_dim must be >= 1, got {obs_dim}, {action_dim}")
        self.obs_dim = int(obs_dim)
        self.action_dim = int(action_dim)
        self.config = config
        self.seed = int(seed)
        self.device = torch.device(device)
        self.rng = np.random.default_rng(seed)  # exploration (noise, epsilon-greedy)
        self.torch_rng = torch.Generator(device=self.device).manual_seed(seed)  # sampling inside torch
        self.noise: ActionNoise | None = None  # exploration noise of deterministic policies
        self.num_updates = 0

    # ---- acting and learning ----

    @abstractmethod
    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        """Action(s) for obs of shape (obs_dim,) or (B, obs_dim).

        Continuous agents return float32 in [-1, 1] of shape (action_dim,) or (B, action_dim);
        discrete agents return int64 of shape () or (B,). ``explore=False`` is the greedy policy.
        """

    @abstractmethod
    def update(self, batch: BatchLike) -> dict[str, Any]:
        """One gradient step. Returns float losses and ``td_errors``: |y - Q(s, a)|, float32, shape (B,)."""

    def reset(self) -> None:
        """Start of an episode: restarts temporally correlated exploration noise."""
        if self.noise is not None:
            self.noise.reset()

    # ---- helpers for subclasses ----

    def _obs_tensor(self, obs: np.ndarray) -> tuple[torch.Tensor, bool]:
        obs = np.asarray(obs, dtype=np.float32)
        single = obs.ndim == 1
        if obs.ndim not in (1, 2) or obs.shape[-1] != self.obs_dim:
            raise ValueError(f"obs must have shape ({self.obs_dim},) or (B, {self.obs_dim}), got {obs.shape}")
        t = _as_tensor(obs, torch.float32, self.device)
        return (t.unsqueeze(0) if single else t), single

    def _batch(self, batch: BatchLike) -> TensorBatch:
        return to_tensor_batch(batch, self.discrete, self.device)

    @staticmethod
    def _results(names: Sequence[str], values: Sequence[torch.Tensor], td_errors: torch.Tensor) -> dict[str, Any]:
        """One host sync for all scalars and one ``.numpy()`` for the TD errors."""
        out: dict[str, Any] = dict(zip(names, torch.stack(list(values)).tolist(), strict=True))
        out["td_errors"] = td_errors.cpu().numpy()
        return out

    # ---- what to save ----

    @abstractmethod
    def _saved_modules(self) -> dict[str, nn.Module]: ...

    @abstractmethod
    def _policy_modules(self) -> dict[str, nn.Module]: ...

    @abstractmethod
    def _optimizers(self) -> dict[str, torch.optim.Optimizer]: ...

    def _extra_tensors(self) -> dict[str, torch.Tensor]:
        """Learnable tensors outside modules (SAC's log_alpha); loaded in place."""
        return {}

    # ---- state dicts ----

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Everything needed to resume training exactly, as a flat dict of independent contiguous tensors.

        Networks, targets, optimizer moments, counters and random generator states; not the state of
        Ornstein-Uhlenbeck noise, which restarts at the next episode anyway.
        """
        out: dict[str, torch.Tensor] = {}
        for prefix, module in self._saved_modules().items():
            out.update({f"{prefix}.{k}": _snapshot(v) for k, v in module.state_dict().items()})
        out.update({k: _snapshot(v) for k, v in self._extra_tensors().items()})
        for name, opt in self._optimizers().items():
            out.update(flatten_optimizer(f"optim.{name}", opt))
        for c in self.counters:
            out[f"counter.{c}"] = torch.tensor(int(getattr(self, c)), dtype=torch.int64)
        out["rng.numpy"] = numpy_rng_to_tensor(self.rng)
        out["rng.torch"] = self.torch_rng.get_state().clone()
        return out

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Loads ``state_dict()`` output. Raises KeyError on missing or unexpected entries."""
        expected = set(self._expected_keys())
        opt_prefixes = tuple(f"optim.{n}." for n in self._optimizers())
        keys = set(state)
        missing = expected - keys
        unexpected = {k for k in keys - expected if not k.startswith(opt_prefixes)}
        if missing or unexpected:
            raise KeyError(f"state dict mismatch: missing {sorted(missing)}, unexpected {sorted(unexpected)}")
        for prefix, module in self._saved_modules().items():
            module.load_state_dict(_strip(state, prefix))
        with torch.no_grad():
            for k, t in self._extra_tensors().items():
                t.copy_(state[k])
        for name, opt in self._optimizers().items():
            load_flat_optimizer(f"optim.{name}", opt, state)
        for c in self.counters:
            setattr(self, c, int(state[f"counter.{c}"]))
        numpy_rng_from_tensor(self.rng, state["rng.numpy"])
        self.torch_rng.set_state(state["rng.torch"].clone())

    def _expected_keys(self) -> list[str]:
        keys = [f"{p}.{k}" for p, m in self._saved_modules().items() for k in m.state_dict()]
        keys += list(self._extra_tensors())
        keys += [f"counter.{c}" for c in self.counters] + ["rng.numpy", "rng.torch"]
        return keys

    def policy_state_dict(self) -> dict[str, torch.Tensor]:
        """Only what acting needs (the actor, or the Q network): what the learner broadcasts."""
        return {
            f"{prefix}.{k}": _snapshot(v)
            for prefix, module in self._policy_modules().items()
            for k, v in module.state_dict().items()
        }

    def load_policy_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        modules = self._policy_modules()
        known = tuple(f"{p}." for p in modules)
        unexpected = [k for k in state if not k.startswith(known)]
        if unexpected:
            raise KeyError(f"unexpected policy keys {unexpected}; expected prefixes {list(modules)}")
        for prefix, module in modules.items():
            module.load_state_dict(_strip(state, prefix))

    def _input_norm(self) -> nn.Module:
        """The networks' first stage: (obs - input_shift) / input_scale, or the identity."""
        return input_normalization(self.obs_dim, self.config.input_shift, self.config.input_scale)

    def hparams(self) -> dict[str, Any]:
        """JSON-safe description (for safetensors metadata, logs): rebuild with ``make_agent(**...)``."""
        return {
            "name": self.name,
            "obs_dim": self.obs_dim,
            "action_dim": self.action_dim,
            "seed": self.seed,
            **{k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self.config).items()},
        }

    def __repr__(self) -> str:
        return f"{type(self).__name__}(obs_dim={self.obs_dim}, action_dim={self.action_dim}, {self.config})"


def _strip(state: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    n = len(prefix) + 1
    return {k[n:]: v for k, v in state.items() if k.startswith(prefix + ".")}


class NoisyDeterministicAgent(Agent):
    """Agents whose policy is a deterministic actor plus additive exploration noise (DDPG, TD3)."""

    actor: nn.Module
    noise: Any

    @torch.no_grad()
    def act(self, obs: np.ndarray, explore: bool = True) -> np.ndarray:
        x, single = self._obs_tensor(obs)
        action = self.actor(x).cpu().numpy()
        if explore and self.noise is not None:
            action = np.clip(action + self.noise(action.shape), -1.0, 1.0)
        return action[0] if single else action
