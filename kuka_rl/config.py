"""Run configuration: one YAML file per method, in ROS 2 params format, read by the trainer and the nodes.

File layout (``ros2 run ... --ros-args --params-file config/ddpg.yaml`` reads the same file)::

    sim_node:
      ros__parameters: {height_hack: true, action_type: continuous, objects: default, ...}   # SimConfig
    actor_node:
      ros__parameters: {explore: true, ...}                                                  # ActorConfig
    learner_node:
      ros__parameters:                                                                       # LearnerConfig
        method: ddpg_per_ger
        agent: ddpg
        agent_params: {hidden_sizes: [400, 300], noise_sigma: 1.0}   # -> kuka_rl.agents.make_config
        replay: per
        ...

Every key has a typed default (the dataclasses below; the comment gives its source). ``load_config``
rejects, before any training starts, with a ``ValueError`` naming the key: unknown sections or keys,
wrong types, unknown method/agent/mode names, out-of-range values and inconsistent combinations
(e.g. a discrete agent with continuous actions, a 2-D GER without the height hack).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml

METHODS: dict[str, str] = {
    "ddqn": "Double DQN, discrete actions (report §2, baseline)",
    "ddqn_per": "Double DQN + prioritized replay (report §5)",
    "ddpg": "DDPG (report §4.1)",
    "ddpg_per": "DDPG + prioritized replay (report §4.2)",
    "ddpg_her": "DDPG + hindsight experience replay, strategy final (report §4.3)",
    "ddpg_per_ger": "DDPG + PER + Gaussian extrinsic reward (report §4.5)",
    "td3": "TD3 (Fujimoto et al. 2018)",
    "sac": "SAC (Haarnoja et al. 2018)",
    "ddpg_per_ger_scratch": "DDPG + PER + GER refit from scratch every N episodes (report §7)",
    "ddpg_per_ger_potential": "DDPG + PER + potential-based GER shaping (report §7, Ng et al. 1999)",
    "ddpg_per_ger_yaw": "DDPG + PER + GER with the object-yaw feature (beyond the report)",
    "ddpg_per_ger_3d": "DDPG + PER + 3-D GER, height hack off (report §7)",
}
AGENT_NAMES = ("ddqn", "ddpg", "td3", "sac")
DISCRETE_AGENTS = ("ddqn",)
GER_MODES = ("none", "prior", "from_scratch", "potential")


@dataclasses.dataclass
class SimConfig:
    """``sim_node``: the environment (``kuka_rl.envs.KukaGraspEnv``)."""

    height_hack: bool = True  # report §5 ("we kept height-hack open")
    action_type: str = "continuous"  # "discrete" for DDQN (report §2)
    objects: str = "default"  # "default" (10 fixed objects), "train" or "test" split (DESIGN.md)
    num_objects: int = 1  # objects in the tray per episode (stock env default is 5; report Fig. 2 is per object)
    include_object_yaw: bool = False  # the report's features lacked it (DESIGN.md)


@dataclasses.dataclass
class ActorConfig:
    """``actor_node``: acting."""

    explore: bool = True  # exploration noise / epsilon during training episodes
    sim_timeout_s: float = 5.0  # actor_node: give up on a silent sim after this long (DESIGN.md)


@dataclasses.dataclass
class LearnerConfig:
    """``learner_node`` and the in-process trainer: algorithm, replay, shaping, schedule."""

    method: str = "ddpg"  # label, one of METHODS
    agent: str = "ddpg"  # one of AGENT_NAMES
    agent_params: dict[str, Any] = dataclasses.field(default_factory=dict)  # agent config overrides
    seed: int = 0
    episodes: int = 50_000  # report §4.1, Fig. 1/3
    batch_size: int = 64  # not in the report; SB3 DDPG uses 256, CleanRL 256; small keeps CPU cost low
    buffer_capacity: int = 100_000  # not in the report; CleanRL uses 1e6
    warmup_steps: int = 1_000  # random-action steps before learning (SB3 learning_starts); 0 with burn-in
    updates_per_step: float = 1.0  # gradient steps per env step (update-to-data ratio)
    replay: str = "uniform"  # "uniform" or "per"
    per_scheme: str = "report"  # "report" (§4.2) or "schaul" (Schaul et al. 2016)
    per_alpha: float = 0.4  # report §4.2
    per_error_bound: float = 0.0  # 0 = auto: 1.0, 2.0 with additive GER (report §4.2, §4.5)
    her: bool = False
    her_strategy: str = "final"  # report §4.3; "future" (Andrychowicz et al. 2017)
    her_k: int = 4  # "future" only (Andrychowicz et al. 2017)
    her_only_failed: bool = True  # report §4.3: relabel only zero-reward episodes
    her_tolerance: float = 0.01  # metres
    ger_mode: str = "none"  # "none", "prior" (report §4.5), "from_scratch", "potential" (report §7)
    ger_dim: int = 2  # 2 with the height hack (report §4.5), 3 without (report §7)
    ger_min_successes: int = 5  # kuka_rl.rewards.DEFAULT_MIN_SUCCESSES
    ger_refit_every: int = 100  # from_scratch: the report's N (kuka_rl.rewards.DEFAULT_REFIT_EVERY)
    # from_scratch: random burn-in until every object has a success (report §7), at most this many episodes
    ger_burn_in_max_episodes: int = 2_000
    burn_in_file: str = ""  # replay buffer saved by `kuka_rl burn-in` (report §4.4); "" = none
    burn_in_transitions: int = 10_000  # report §4.4
    checkpoint_every: int = 1_000  # episodes
    torch_threads: int = 1  # torch intra-op threads for learning (the SB3 comparisons use 1 as well)
    tensorboard: bool = True


SECTIONS: dict[str, type] = {"sim_node": SimConfig, "actor_node": ActorConfig, "learner_node": LearnerConfig}


@dataclasses.dataclass
class Config:
    """A whole run: the three node sections."""

    sim: SimConfig = dataclasses.field(default_factory=SimConfig)
    actor: ActorConfig = dataclasses.field(default_factory=ActorConfig)
    learner: LearnerConfig = dataclasses.field(default_factory=LearnerConfig)

    def to_dict(self) -> dict[str, Any]:
        """The ROS params layout (what ``load_config`` reads), JSON/YAML-safe."""
        return {
            "sim_node": {"ros__parameters": dataclasses.asdict(self.sim)},
            "actor_node": {"ros__parameters": dataclasses.asdict(self.actor)},
            "learner_node": {"ros__parameters": copy.deepcopy(dataclasses.asdict(self.learner))},
        }

    def save(self, path: str | Path) -> None:
        Path(path).write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))

    # ---- derived values ----

    @property
    def discrete(self) -> bool:
        return self.sim.action_type == "discrete"

    @property
    def ger_enabled(self) -> bool:
        return self.learner.ger_mode != "none"

    @property
    def per_error_bound(self) -> float:
        if self.learner.per_error_bound > 0:
            return self.learner.per_error_bound
        return 2.0 if self.learner.ger_mode in ("prior", "from_scratch") else 1.0


# ------------------------------------------------------------------------------------------ loading


def load_config(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Config:
    """Reads and validates a config file; ``overrides`` maps dotted keys
    (``"learner_node.batch_size"``, ``"learner_node.agent_params.hidden_sizes"``) to values."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"config file {str(path)!r} does not exist")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise ValueError(f"config file {str(path)!r} is not valid YAML: {error}") from None
    return config_from_dict(data if data is not None else {}, overrides, source=str(path))


def config_from_dict(
    data: Mapping[str, Any], overrides: Mapping[str, Any] | None = None, source: str = "config"
) -> Config:
    """Validates a ROS-params-shaped dict (see the module docstring) into a ``Config``."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{source}: top level must be a mapping of node names, got {type(data).__name__}")
    data = copy.deepcopy(dict(data))
    for dotted, value in (overrides or {}).items():
        _apply_override(data, dotted, value)
    unknown = sorted(set(data) - set(SECTIONS))
    if unknown:
        raise ValueError(f"{source}: unknown section {unknown[0]!r}; valid: {', '.join(SECTIONS)}")
    built: dict[str, Any] = {}
    for section, cls in SECTIONS.items():
        node = data.get(section, {}) or {}
        if not isinstance(node, Mapping) or set(node) - {"ros__parameters"}:
            raise ValueError(f"{source}: section {section!r} must hold only 'ros__parameters'")
        params = node.get("ros__parameters", {}) or {}
        if not isinstance(params, Mapping):
            raise ValueError(f"{source}: {section}.ros__parameters must be a mapping")
        built[section] = _build_section(cls, section, params, source)
    config = Config(sim=built["sim_node"], actor=built["actor_node"], learner=built["learner_node"])
    validate(config, source)
    return config


def _apply_override(data: dict[str, Any], dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    if len(parts) < 2:
        raise ValueError(f"override {dotted!r} must be 'node_name.key'")
    node = data.setdefault(parts[0], {})
    if not isinstance(node, dict):
        raise ValueError(f"override {dotted!r}: section {parts[0]!r} is not a mapping")
    target = node.setdefault("ros__parameters", {})
    for part in parts[1:-1]:
        target = target.setdefault(part, {})
        if not isinstance(target, dict):
            raise ValueError(f"override {dotted!r}: {part!r} is not a mapping")
    target[parts[-1]] = value


def _build_section(cls: type, section: str, params: Mapping[str, Any], source: str) -> Any:
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    values = {}
    for key, value in params.items():
        name = f"{section}.{key}"
        if key not in fields:
            raise ValueError(f"{source}: unknown key {name!r}; valid: {', '.join(fields)}")
        values[key] = _check_type(name, value, hints[key], source)
    return cls(**values)


def _check_type(name: str, value: Any, hint: Any, source: str) -> Any:
    """int for int (not bool), int or float for float, bool for bool, str for str, mapping for dict."""
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        hint = next(a for a in args if a is not type(None))
        origin = typing.get_origin(hint)
    if hint is bool:
        ok = isinstance(value, bool)
    elif hint is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif hint is float:
        ok = isinstance(value, int | float) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif hint is str:
        ok = isinstance(value, str)
    elif origin is dict or hint is dict:
        ok = isinstance(value, Mapping)
        value = dict(value) if ok else value
    else:  # pragma: no cover - schema uses only the types above
        ok = True
    if not ok:
        expected = getattr(hint, "__name__", str(hint))
        raise ValueError(f"{source}: key {name!r} must be of type {expected}, got {value!r}")
    return value


def _require(ok: bool, source: str, key: str, message: str) -> None:
    if not ok:
        raise ValueError(f"{source}: key {key!r} {message}")


def validate(config: Config, source: str = "config") -> None:
    """Range and consistency checks; raises ValueError naming the offending key."""
    s, a, lr = config.sim, config.actor, config.learner
    _require(s.action_type in ("continuous", "discrete"), source, "sim_node.action_type",
             f"must be 'continuous' or 'discrete', got {s.action_type!r}")
    _require(s.num_objects >= 1, source, "sim_node.num_objects", f"must be >= 1, got {s.num_objects}")
    from kuka_rl.envs import resolve_object_ids

    try:
        resolve_object_ids(s.objects)
    except ValueError as error:
        raise ValueError(f"{source}: key 'sim_node.objects': {error}") from None
    _require(a.sim_timeout_s > 0, source, "actor_node.sim_timeout_s", f"must be > 0, got {a.sim_timeout_s}")

    _require(lr.method in METHODS, source, "learner_node.method",
             f"names an unknown method {lr.method!r}; valid: {', '.join(METHODS)}")
    _require(lr.agent in AGENT_NAMES, source, "learner_node.agent",
             f"names an unknown agent {lr.agent!r}; valid: {', '.join(AGENT_NAMES)}")
    discrete_agent = lr.agent in DISCRETE_AGENTS
    _require(discrete_agent == config.discrete, source, "sim_node.action_type",
             f"{s.action_type!r} does not fit agent {lr.agent!r}")
    _check_agent_params(lr.agent, lr.agent_params, source)
    for key in ("episodes", "batch_size", "buffer_capacity", "her_k", "ger_refit_every", "checkpoint_every",
                "burn_in_transitions"):
        _require(getattr(lr, key) >= 1, source, f"learner_node.{key}", f"must be >= 1, got {getattr(lr, key)}")
    _require(lr.warmup_steps >= 0, source, "learner_node.warmup_steps", f"must be >= 0, got {lr.warmup_steps}")
    _require(math.isfinite(lr.updates_per_step) and lr.updates_per_step >= 0, source,
             "learner_node.updates_per_step", f"must be finite and >= 0, got {lr.updates_per_step}")
    _require(lr.replay in ("uniform", "per"), source, "learner_node.replay",
             f"must be 'uniform' or 'per', got {lr.replay!r}")
    _require(lr.per_scheme in ("report", "schaul"), source, "learner_node.per_scheme",
             f"must be 'report' or 'schaul', got {lr.per_scheme!r}")
    _require(0.0 <= lr.per_alpha <= 1.0, source, "learner_node.per_alpha", f"must lie in [0, 1], got {lr.per_alpha}")
    _require(lr.per_error_bound == 0.0 or lr.per_error_bound >= 0.01, source, "learner_node.per_error_bound",
             f"must be 0 (auto) or >= 0.01, got {lr.per_error_bound}")
    _require(lr.her_strategy in ("final", "future"), source, "learner_node.her_strategy",
             f"must be 'final' or 'future', got {lr.her_strategy!r}")
    _require(lr.her_tolerance >= 0, source, "learner_node.her_tolerance", f"must be >= 0, got {lr.her_tolerance}")
    _require(lr.ger_mode in GER_MODES, source, "learner_node.ger_mode",
             f"names an unknown GER mode {lr.ger_mode!r}; valid: {', '.join(GER_MODES)}")
    _require(lr.ger_dim in (2, 3), source, "learner_node.ger_dim", f"must be 2 or 3, got {lr.ger_dim}")
    if config.ger_enabled:
        want = 2 if s.height_hack else 3
        _require(lr.ger_dim == want, source, "learner_node.ger_dim",
                 f"must be {want} with sim_node.height_hack={s.height_hack} (report §4.5, §7)")
    _require(lr.ger_min_successes >= 2, source, "learner_node.ger_min_successes",
             f"must be >= 2, got {lr.ger_min_successes}")
    _require(lr.torch_threads >= 1, source, "learner_node.torch_threads", f"must be >= 1, got {lr.torch_threads}")
    _require(lr.ger_burn_in_max_episodes >= 0, source, "learner_node.ger_burn_in_max_episodes",
             f"must be >= 0, got {lr.ger_burn_in_max_episodes}")
    _require(not (lr.her and config.ger_enabled), source, "learner_node.her",
             "cannot be combined with learner_node.ger_mode (HER changes the observation the GER reads)")
    if lr.burn_in_file:
        _require(Path(lr.burn_in_file).exists(), source, "learner_node.burn_in_file",
                 f"names a file that does not exist: {lr.burn_in_file!r}")


def _check_agent_params(agent: str, params: Mapping[str, Any], source: str) -> None:
    from kuka_rl.agents import AGENTS

    cls = AGENTS[agent].Config
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    for key, value in params.items():
        name = f"learner_node.agent_params.{key}"
        _require(key in fields, source, name, f"is not a {agent} hyperparameter; valid: {', '.join(fields)}")
        hint = hints[key]
        if typing.get_origin(hint) is tuple:
            ok = isinstance(value, list | tuple) and len(value) > 0 and all(
                isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in value
            )
            _require(ok, source, name, f"must be a non-empty list of positive integers, got {value!r}")
        else:
            _check_type(name, value, hint, source)
        if isinstance(value, int | float) and not isinstance(value, bool):
            _require(math.isfinite(value), source, name, f"must be finite, got {value!r}")
            if key.endswith(("_lr", "learning_rate", "sigma")) and key != "noise_sigma":
                _require(value > 0, source, name, f"must be > 0, got {value!r}")
            if key in ("gamma", "tau"):
                _require(0.0 <= value <= 1.0, source, name, f"must lie in [0, 1], got {value!r}")
            if key == "noise_sigma":
                _require(value >= 0, source, name, f"must be >= 0, got {value!r}")
    from kuka_rl.agents import make_config

    try:
        make_config(agent, **params)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{source}: key 'learner_node.agent_params': {error}") from None


def agent_kwargs(config: Config) -> dict[str, Any]:
    """``agent_params`` with lists turned into tuples, ready for ``make_agent``."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in config.learner.agent_params.items()}


CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"


def method_config_path(method: str) -> Path:
    """``config/<method>.yaml`` in the source tree."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; valid: {', '.join(METHODS)}")
    return CONFIG_DIR / f"{method}.yaml"
