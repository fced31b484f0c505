"""Run configuration: one typed schema for every key, read from ROS 2 params files by the trainer and the nodes.

A run is three node sections (``kuka_rl train --config`` and ``--ros-args --params-file`` read the same files)::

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

Layers: ``config/base.yaml`` holds what every method shares and ``config/<method>.yaml`` only what the
method changes. A file is read on top of the ``base.yaml`` beside it (``config_layers``), which is on top
of the schema defaults; mappings merge key by key, as ROS 2 merges ``--params-file base.yaml
--params-file <method>.yaml``, so the nodes and the trainer see the same values.

The schema (``SimConfig``, ``ActorConfig``, ``LearnerConfig``; ``NODE_PARAMS`` for each node's own
parameters, which no run file holds) states each key's type, range or allowed values, default and
description once; ``kuka_rl.ros.params`` generates the nodes' typed ROS parameter descriptors from it.
Types are strict (an int is not a bool, a float accepts an int). ``load_config`` and
``config_from_dict`` reject, before anything runs, with a ``ValueError`` naming the dotted key: unknown
sections or keys, wrong types, values out of range and inconsistent combinations (a discrete agent with
continuous actions, a 2-D GER without the height hack, ...).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
import typing
from collections.abc import Hashable, Mapping
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, TypeAdapter, ValidationError, field_validator, model_validator
from pydantic_core import PydanticCustomError

from kuka_rl.rewards.ger import (
    DEFAULT_MIN_SIGMA,
    DEFAULT_MIN_SUCCESSES,
    DEFAULT_REFIT_EVERY,
    MODES,
    error_bound,
)
from kuka_rl.task import MAX_OBJECTS, feature_names, feature_normalization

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
    "recipe": "TD3 + object footprint + scripted burn-in + 3-step returns + 4 updates/step + critic LayerNorm (ours)",
    "recipe_sac": "the recipe with SAC in place of TD3 (ours)",
}
AGENT_NAMES = ("ddqn", "ddpg", "td3", "sac")
DISCRETE_AGENTS = ("ddqn",)
GER_MODES = ("none", *MODES)
#: Each PER scheme's own priority exponent: report §4.2 and Schaul et al. 2016 (proportional variant).
PER_SCHEME_ALPHA = {"report": 0.4, "schaul": 0.6}

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"
MAX_SEED = 2**31 - 1  # a node's seed: fits every seed consumer (numpy, torch, a ROS integer parameter)
MAX_RUN_SEED = MAX_SEED // 100 - 1  # kuka_rl launch gives sim k the seed 100 * learner seed + k (k < 100)
MAX_BUFFER_CAPACITY = 100_000_000  # transitions: a few GB of features; more is a typo, not a plan, on one machine
MAX_TORCH_THREADS = 256  # torch crashes (not an error) on absurd thread counts
BASE_FILE = "base.yaml"


# ------------------------------------------------------------------------------------------ the schema


class Section(BaseModel):
    """Strict, closed: an unknown key or a value of the wrong type is an error, never ignored."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, validate_assignment=True)


class SimConfig(Section):
    """``sim_node``: the environment (``kuka_rl.envs.KukaGraspEnv``)."""

    height_hack: bool = Field(True, description="the env lowers the gripper one step per action on its own (the "
                              "stock env's height hack; report §5 kept it on); off: the agent controls dz (report §7)")
    action_type: Literal["continuous", "discrete"] = Field(
        "continuous", description="'discrete' (the stock env's action table) for DDQN (report §2); sim_node itself "
        "always steps continuous actions, a discrete actor sends the equivalent vector")
    objects: Literal["default", "train100", "train", "mix", "mix_flat", "test"] = Field(
        "default", description="'default' (10 fixed training objects: the report trains on a small set), 'train100' "
        "(the first 100 training-split objects, the default ten among them), 'train' or 'test' (the stock env's "
        "split: object folders ending in 0 are held out), 'mix' (the train split with half the episodes on the "
        "default ten), 'mix_flat' (the mix, each other flat object drawn three times as often)")
    num_objects: int = Field(1, ge=1, le=MAX_OBJECTS, description="objects in the tray per episode (the stock "
                             "env drops 5; the report's Fig. 2 is per object; kuka_rl.task.MAX_OBJECTS at most)")
    include_object_yaw: bool = Field(False, description="add the object's yaw relative to the gripper to the "
                                     "features (beyond the report: its §2 finds nothing indicated the rotation)")
    include_object_footprint: bool = Field(
        False, description="add the object's footprint to the features: the rectangle around its top-down "
        "silhouette (centre, long-axis angle, length, width) relative to the gripper, what a top-down "
        "camera's segmentation gives; a real driver publishes it on /object_footprint")
    include_object_silhouette: bool = Field(
        False, description="with include_object_footprint, add the shape inside the footprint: the area centroid "
        "of the silhouette's convex hull and its width at five stations along the long axis (kuka_rl.task."
        "silhouette_features); the rectangle cannot tell an object from its half turn, these can")
    include_object_height: bool = Field(
        False, description="with include_object_footprint, add the object's height: its highest point relative to "
        "the end effector (object_top_dz), what a top-down depth camera sees; a real driver gives it as the z of "
        "/object_footprint's points")
    include_object_heightmap: bool = Field(
        False, description="with include_object_footprint, add the object's top surface on a 5 x 5 grid over the "
        "footprint rectangle: each cell's highest point relative to the object's highest (kuka_rl.task."
        "heightmap_features), what a top-down depth camera with segmentation sees, hollows and steps the convex "
        "silhouette hides; a real driver publishes the points on /object_cloud")
    physics: Literal["exact", "fast", "fast_randomized"] = Field(
        "exact", description="'exact': the stock env's physics, bit for bit; 'fast': a cheaper training profile "
        "(kuka_rl/envs/physics.py); 'fast_randomized': 'fast' with each object's mass and friction scaled at "
        "random per episode; evaluate under 'exact'")
    future_tolerance_s: float = Field(2.0, gt=0, description="sim_node refuses an ee_cmd stamped further ahead of "
                                      "its clock than this (s): a forged future stamp would make every honest "
                                      "command after it stale (ours; clock skew between hosts must stay below it)")


class ActorConfig(Section):
    """``actor_node``: acting."""

    explore: bool = Field(True, description="exploration noise / epsilon during training episodes")
    sim_timeout_s: float = Field(5.0, gt=0, description="give up on a silent sim after this long (s) and drop the "
                                 "unfinished episode (ours)")
    future_tolerance_s: float = Field(2.0, gt=0, description="refuse an answer, reset response or weights message "
                                      "stamped further ahead of this node's clock than this (s) (ours)")
    stall_timeout_s: float = Field(60.0, ge=0, description="the pair counts as stalled when no episode finished for "
                                   "this long (s) since the last one (or the first reset); 0 = never (ours)")
    weights_session_timeout_s: float = Field(30.0, gt=0, description="follow another learner session's weights only "
                                             "after the followed one has been silent this long (s): a restarted "
                                             "learner is followed, a forged session is not (ours)")
    episodes_per_weights: int = Field(0, ge=0, description="at most this many episodes per policy version from the "
                                      "learner, then wait for the next: paces actors to a learner that trains "
                                      "slower than they act (a high update ratio), so episodes come from a current "
                                      "policy as in the in-process trainer; 0 = no pacing (Ape-X style, ours)")


class LearnerConfig(Section):
    """``learner_node`` and the in-process trainer: algorithm, replay, shaping, schedule."""

    method: Literal[tuple(METHODS)] = Field("ddpg", description="run label: the method (config/<method>.yaml)")
    agent: Literal[AGENT_NAMES] = Field("ddpg", description="'ddqn' (discrete actions), 'ddpg', 'td3' or 'sac'")
    agent_params: dict[str, Any] = Field(
        default_factory=dict, description="agent hyperparameters overriding its defaults (the agent's Config "
        "dataclass in kuka_rl/agents/<agent>.py); validated against that dataclass")
    seed: int = Field(0, ge=0, le=MAX_RUN_SEED, description="run seed: networks, replay sampling and the episodes' env "
                      "seeds")
    episodes: int = Field(50_000, ge=1, description="training episodes (report §4.1, Fig. 1/3)")
    batch_size: int = Field(64, ge=1, description="minibatch size (not in the report; SB3 DDPG and CleanRL use "
                            "256; 64 keeps the CPU cost low)")
    buffer_capacity: int = Field(100_000, ge=1, le=MAX_BUFFER_CAPACITY, description="replay capacity in "
                                 "transitions (not in the report; CleanRL uses 1e6)")
    warmup_steps: int = Field(1_000, ge=0, description="random-action env steps before learning (SB3 "
                              "learning_starts); 0 with a burn-in file")
    n_step: int = Field(1, ge=1, le=8, description="n-step returns (Sutton & Barto 2018 §7.1): each stored "
                        "transition sums up to n discounted rewards and bootstraps with gamma^n; 8 = the whole "
                        "episode (Monte Carlo). 1 = the one-step TD target of every paper here")
    normalize_features: bool = Field(False, description="the networks see each feature as (x - centre) / spread "
                                     "from the task's geometry (kuka_rl.task.FEATURE_NORMALIZATION), inputs of "
                                     "order 1 instead of centimetres; fixed, so a real driver's features get the "
                                     "same transform (ours)")
    mirror_transitions: bool = Field(False, description="also store each transition's mirror image in the world's "
                                     "x-z plane (y -> -y: kuka_rl.task.mirror_features; dy and the wrist turn of "
                                     "the action flip): twice the data, and mirrored objects, shapes the object set "
                                     "lacks (ours)",
                                     json_schema_extra={"constraints": "continuous actions, no HER, no GER"})
    updates_per_step: float = Field(1.0, ge=0, description="gradient steps per env step (update-to-data ratio; "
                                    "SB3 DDPG: 1)")
    replay: Literal["uniform", "per"] = Field("uniform", description="'uniform' or 'per' (prioritized, report §4.2)")
    per_scheme: Literal[tuple(PER_SCHEME_ALPHA)] = Field(
        "report", description="'report' (§4.2: new transitions at priority 1, no importance weights) or 'schaul' "
        "(Schaul et al. 2016: new at the max priority, importance weights with beta annealed 0.4 -> 1)")
    per_alpha: float = Field(0.0, ge=0, le=1, description="priority exponent; 0 = the scheme's own: 0.4 (report "
                             "§4.2) or 0.6 (Schaul et al. 2016)")
    per_error_bound: float = Field(0.0, ge=0, description="priority cap; 0 = auto: 1.0, 2.0 with additive GER "
                                   "(report §4.2, §4.5)", json_schema_extra={"constraints": "0 (auto) or >= 0.01"})
    her: bool = Field(False, description="hindsight experience replay (report §4.3)")
    her_strategy: Literal["final", "future"] = Field("final", description="'final' (report §4.3) or 'future' "
                                                     "(Andrychowicz et al. 2017)")
    her_k: int = Field(4, ge=1, description="'future' only: relabelled goals per transition (Andrychowicz et al. "
                       "2017)")
    her_only_failed: bool = Field(True, description="relabel only zero-reward episodes (report §4.3)")
    her_tolerance: float = Field(0.01, ge=0, description="distance (m) at which an achieved goal counts as "
                                 "reached (ours)")
    ger_mode: Literal[GER_MODES] = Field("none", description="Gaussian extrinsic reward: 'none', 'prior' (report "
                                         "§4.5), 'from_scratch' or 'potential' (report §7; Ng et al. 1999)")
    ger_dim: int = Field(2, ge=2, le=3, description="GER dimensions: 2 (x, y) with the height hack (report §4.5), "
                         "3 (x, y, z) without (report §7)",
                         json_schema_extra={"constraints": "2 with sim_node.height_hack, 3 without, when GER is on"})
    ger_min_successes: int = Field(DEFAULT_MIN_SUCCESSES, ge=2, description="successes an object needs for its own "
                                   "Gaussian; below it uses the pooled fit (ours)")
    ger_refit_every: int = Field(DEFAULT_REFIT_EVERY, ge=1, description="'from_scratch': episodes between refits "
                                 "(the report's N, §7, is unspecified; ours)")
    ger_burn_in_max_episodes: int = Field(2_000, ge=0, description="'from_scratch': random burn-in until every "
                                          "object has a success (report §7), at most this many episodes (ours)")
    ger_min_sigma: float = Field(DEFAULT_MIN_SIGMA, gt=0, description="floor (m) on each fitted standard deviation: "
                                 "keeps R_g finite and not a spike (ours)")
    burn_in_file: str = Field("", description="replay buffer saved by `kuka_rl burn-in` (report §4.4); '' = none",
                              json_schema_extra={"constraints": "an existing file, or ''"})
    burn_in_transitions: int = Field(10_000, ge=1, description="transitions taken from the burn-in file (report "
                                     "§4.4)")
    burn_in_scripted: bool = Field(False, description="collect burn_in_transitions from the scripted controller "
                                   "(kuka_rl.envs.scripted) into <out>/burn_in.safetensors before training and burn "
                                   "in from them; `kuka_rl train` and `kuka_rl launch` do it (ours)",
                                   json_schema_extra={"constraints": "continuous actions, burn_in_file ''"})
    checkpoint_every: int = Field(1_000, ge=1, description="episodes between checkpoints")
    snapshot_every: int = Field(0, ge=0, description="episodes between policy snapshots in <out>/snapshots/ "
                                "(policy files, what `kuka_rl select` picks from); 0 = none")
    torch_threads: int = Field(1, ge=1, le=MAX_TORCH_THREADS, description="torch intra-op threads for learning "
                               "(the SB3 comparisons use 1 as well)")
    tensorboard: bool = Field(True, description="write TensorBoard scalars to <out>/tb")

    @field_validator("per_error_bound")
    @classmethod
    def _bound_is_auto_or_usable(cls, value: float) -> float:
        if 0 < value < 0.01:  # below PER's epsilon floor (0.01, report §4.2) every priority would be the bound
            raise PydanticCustomError("error_bound", "must be 0 (auto) or >= 0.01")
        return value

    @field_validator("burn_in_file")
    @classmethod
    def _burn_in_file_exists(cls, value: str) -> str:
        if value and not Path(value).exists():
            raise PydanticCustomError("missing_file", "names a file that does not exist")
        return value


SECTIONS: dict[str, type[Section]] = {"sim_node": SimConfig, "actor_node": ActorConfig, "learner_node": LearnerConfig}


class SimNodeParams(Section):
    """sim_node's own parameters (beside its section of the run)."""

    seed: int = Field(0, ge=0, le=MAX_SEED, description="episode seeds: episode k uses the env seed the in-process "
                      "trainer uses")
    joint_names: list[str] = Field(default_factory=list, description="names published in joint_states, one per "
                                   "joint of the arm model (iiwa + gripper); [] = the model's own names")
    publish_clock: bool = Field(True, description="publish sim time on /clock (global: one sim per graph should)")

    @field_validator("joint_names")
    @classmethod
    def _names_not_empty(cls, names: list[str]) -> list[str]:
        if not all(names):
            raise PydanticCustomError("empty_name", "must not hold an empty name")
        return names


class ActorNodeParams(Section):
    """actor_node's own parameters."""

    actor_id: str = Field("", pattern=r"^([A-Za-z0-9_./-]{1,64})?$", description="id in episode messages; '' = "
                          "the namespace (arm0; 'actor' at the root)")
    seed: int = Field(-1, ge=-1, le=MAX_SEED, description="exploration seed; -1 = derived from learner_node.seed and "
                      "actor_id")
    episodes: int = Field(0, ge=0, description="stop acting after this many episodes (0 = no limit)")
    status_period_s: float = Field(1.0, gt=0, description="period of actor_status (s)")
    exit_on_stall: bool = Field(False, description="exit with code 75 when stalled (actor_node.stall_timeout_s), so "
                                "the launcher restarts the sim/actor pair")
    run_key_file: str = Field("", description="run key file (mode 0600): tag /episodes and accept only tagged "
                              "/policy_weights (HMAC-SHA256); '' = no authentication")
    episode_subscribers: int = Field(1, ge=1, le=16, description="send episodes once this many /episodes "
                                     "subscribers are matched (2 with a recorder: `kuka_rl launch --record`)")
    resend_after_s: float = Field(5.0, gt=0, description="send an episode again when the learner has not "
                                  "acknowledged it this long (s) after it was sent (/episode_acks)")
    max_unacked: int = Field(1000, ge=1, description="episodes kept until the learner acknowledges them; beyond "
                             "it the oldest is dropped and counted lost (outbox_full)")


class LearnerNodeParams(Section):
    """learner_node's own parameters."""

    out: str = Field("runs/learner", min_length=1, description="run directory: checkpoint/, progress.csv, "
                     "summary.json")
    resume: bool = Field(False, description="continue from <out>/checkpoint")
    weights_every: int = Field(50, ge=1, description="publish policy weights every K gradient updates")
    metrics_period_s: float = Field(1.0, gt=0, description="period of /learner/metrics (s)")
    weights_refresh_s: float = Field(5.0, gt=0, description="republish the current weights (newly stamped) at "
                                     "least this often (s): the actors' sign that this learner session is alive")
    max_streams: int = Field(128, ge=1, description="episode streams (actor/session) tracked at once; a new one "
                             "beyond it is refused unless the least recently active one is idle (stream_idle_s)")
    stream_idle_s: float = Field(300.0, gt=0, description="a stream silent this long (s) may make room for a new one")
    ack_period_s: float = Field(0.5, gt=0, description="period (s) of /episode_acks for the streams that sent "
                                "episodes since the last ones (every stream's go out every 5 s)")
    run_key_file: str = Field("", description="run key file (mode 0600): accept only tagged /episodes and tag "
                              "/policy_weights (HMAC-SHA256); '' = no authentication")


NodeParams = SimNodeParams | ActorNodeParams | LearnerNodeParams
NODE_PARAMS: dict[str, type[Section]] = {
    "sim_node": SimNodeParams, "actor_node": ActorNodeParams, "learner_node": LearnerNodeParams,
}


class Config(BaseModel):
    """A whole run: the three node sections, checked for consistency across them."""

    model_config = ConfigDict(extra="forbid", strict=True, validate_by_name=True, validate_by_alias=True)

    sim: SimConfig = Field(default_factory=SimConfig, alias="sim_node")
    actor: ActorConfig = Field(default_factory=ActorConfig, alias="actor_node")
    learner: LearnerConfig = Field(default_factory=LearnerConfig, alias="learner_node")

    @model_validator(mode="after")
    def _consistent(self) -> Config:
        s, lr = self.sim, self.learner
        if (lr.agent in DISCRETE_AGENTS) != self.discrete:
            _inconsistent("sim_node.action_type", f"{s.action_type!r} does not fit agent {lr.agent!r}")
        _check_agent_params(lr.agent, lr.agent_params)
        if s.include_object_silhouette and not s.include_object_footprint:
            _inconsistent("sim_node.include_object_silhouette", "needs sim_node.include_object_footprint: true (the "
                          "silhouette features describe the footprint's inside)")
        if s.include_object_height and not s.include_object_footprint:
            _inconsistent("sim_node.include_object_height", "needs sim_node.include_object_footprint: true (the "
                          "height travels as the footprint polygon's z)")
        if s.include_object_heightmap and not s.include_object_footprint:
            _inconsistent("sim_node.include_object_heightmap", "needs sim_node.include_object_footprint: true (the "
                          "height map's grid lies on the footprint rectangle)")
        if self.ger_enabled and lr.ger_dim != (2 if s.height_hack else 3):
            _inconsistent("learner_node.ger_dim", f"must be {2 if s.height_hack else 3} with sim_node.height_hack="
                          f"{s.height_hack} (report §4.5, §7)")
        if lr.her and self.ger_enabled:
            _inconsistent("learner_node.her", "cannot be combined with learner_node.ger_mode (HER changes the "
                          "observation the GER reads)")
        if lr.burn_in_scripted and (self.discrete or lr.burn_in_file):
            _inconsistent("learner_node.burn_in_scripted", "needs continuous actions and burn_in_file '' (the "
                          "scripted controller is continuous; it makes the file)")
        if lr.normalize_features and {"input_shift", "input_scale"} & set(lr.agent_params):
            _inconsistent("learner_node.normalize_features", "sets agent_params.input_shift and input_scale itself: "
                          "drop them from agent_params, or set normalize_features false")
        obs_dim = len(agent_feature_names(self))
        if bool(lr.agent_params.get("input_shift")) != bool(lr.agent_params.get("input_scale")):
            _inconsistent("learner_node.agent_params.input_shift", "and input_scale go together: set both or neither")
        for key in ("input_shift", "input_scale"):
            if len(lr.agent_params.get(key, ())) not in (0, obs_dim):
                _inconsistent(f"learner_node.agent_params.{key}", f"needs one value per observation column "
                              f"({obs_dim}), got {len(lr.agent_params[key])}")
        if lr.mirror_transitions and (self.discrete or lr.her or self.ger_enabled or s.include_object_heightmap):
            _inconsistent("learner_node.mirror_transitions", "needs continuous actions, no HER, no GER and no "
                          "sim_node.include_object_heightmap (a relabelled goal, a per-object GER fit or a height "
                          "map's cells have no mirror image here)")
        if lr.n_step > 1 and (lr.her or self.ger_enabled):
            _inconsistent("learner_node.n_step", "> 1 cannot be combined with HER or a GER (both rewrite one-step "
                          "transitions after they are stored)")
        return self

    def to_dict(self) -> dict[str, Any]:
        """The ROS params layout (what ``load_config`` reads), JSON/YAML-safe."""
        return {section: {"ros__parameters": copy.deepcopy(getattr(self, name).model_dump())}
                for section, name in _FIELD_OF.items()}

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
    def per_alpha(self) -> float:
        """The PER exponent the buffer uses: the key's value, or the scheme's own when it is 0."""
        return self.learner.per_alpha or PER_SCHEME_ALPHA[self.learner.per_scheme]

    @property
    def per_error_bound(self) -> float:
        """The PER priority cap: the key's value, or ``kuka_rl.rewards.error_bound`` of the GER mode when 0."""
        if self.learner.per_error_bound > 0:
            return self.learner.per_error_bound
        return error_bound(self.learner.ger_mode if self.ger_enabled else None)


_FIELD_OF = {"sim_node": "sim", "actor_node": "actor", "learner_node": "learner"}


def _inconsistent(key: str, message: str) -> None:
    raise PydanticCustomError("inconsistent", "{key} {message}", {"key": key, "message": message})


# ------------------------------------------------------------------------------------------ loading


def config_layers(path: str | Path) -> list[Path]:
    """The files a params file stands for, in merge order: the ``base.yaml`` beside it (when there is one
    and it is not that file), then the file. ROS gets the same list as repeated ``--params-file``."""
    path = Path(path)
    base = path.parent / BASE_FILE
    if path.name != BASE_FILE and base.is_file():
        return [base, path]
    return [path]


class _YamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader (YAML 1.1) reading ``1e-4``, a float without a dot, as a float, as YAML 1.2 and the
    ROS 2 parameter parser do: a value means the same in a config file, an experiment file and ``--set``. A key
    written twice in one mapping is refused (PyYAML keeps the last silently: an edit that seems to do nothing)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: set[Any] = set()
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":  # `<<: *anchor` may be overridden key by key
                continue
            key = self.construct_object(key_node, deep=deep)
            if isinstance(key, Hashable) and key in seen:
                raise yaml.constructor.ConstructorError("while constructing a mapping", node.start_mark,
                                                        f"found the key {key!r} twice", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


_YamlLoader.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+$"),
                                  list("-+0123456789."))


def load_yaml(text: str, source: str) -> Any:
    """YAML text as Python data; invalid YAML is a ValueError naming ``source``."""
    try:
        return yaml.load(text, Loader=_YamlLoader)
    except yaml.YAMLError as error:
        raise ValueError(f"{source} is not valid YAML: {error}") from None


def read_text_file(path: str | Path, what: str) -> str:
    """A UTF-8 text file's contents; a ValueError naming ``what`` and the path when it is missing, a folder,
    unreadable or not UTF-8."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"{what} {str(path)!r} is a folder, not a file")
    if not path.exists():
        raise ValueError(f"{what} {str(path)!r} does not exist")
    try:
        return path.read_text(encoding="utf-8")
    except OSError as error:
        raise ValueError(f"cannot read {what} {str(path)!r}: {error.strerror}") from None
    except UnicodeDecodeError as error:
        raise ValueError(f"{what} {str(path)!r} is not UTF-8 text ({error.reason} at byte {error.start})") from None


def read_params_file(path: str | Path) -> dict[str, Any]:
    """One params file as a mapping ({} when empty); a ValueError names the file when it cannot be read."""
    path = Path(path)
    data = load_yaml(read_text_file(path, "config file"), f"config file {str(path)!r}")
    if data is not None and not isinstance(data, Mapping):
        raise ValueError(f"config file {str(path)!r}: top level must be a mapping of node names, "
                         f"got {type(data).__name__}")
    return dict(data or {})


def merge_layers(*layers: Mapping[str, Any]) -> dict[str, Any]:
    """Later layers win key by key; nested mappings merge (as ROS merges several params files), lists do not."""
    out: dict[str, Any] = {}
    for layer in layers:
        for key, value in layer.items():
            if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
                out[key] = merge_layers(out[key], value)
            else:
                out[key] = copy.deepcopy(dict(value) if isinstance(value, Mapping) else value)
    return out


def load_config(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Config:
    """Reads and validates a config file on its layers (``config_layers``); ``overrides`` maps dotted keys
    (``"learner_node.batch_size"``, ``"learner_node.agent_params.hidden_sizes"``) to values."""
    data = merge_layers(*(read_params_file(layer) for layer in config_layers(path)))
    return config_from_dict(data, overrides, source=str(path))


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
    sections: dict[str, Any] = {}
    for section in SECTIONS:
        node = data.get(section) or {}
        if not isinstance(node, Mapping) or set(node) - {"ros__parameters"}:
            raise ValueError(f"{source}: section {section!r} must hold only 'ros__parameters'")
        params = node.get("ros__parameters") or {}
        if not isinstance(params, Mapping):
            raise ValueError(f"{source}: {section}.ros__parameters must be a mapping")
        sections[section] = dict(params)
    try:
        return Config.model_validate(sections)
    except ValidationError as error:
        raise ValueError(describe_errors(error, source)) from None


#: What a resumed run may change (`kuka_rl train --resume --set`): how it goes on learning, never what its
#: networks, replay buffer, rewards or episodes are, which the checkpoint holds. A fine-tune at a lower learning
#: rate or exploration noise continues a run this way.
RESUMABLE_KEYS = frozenset({
    *(f"learner_node.agent_params.{key}" for key in ("actor_lr", "critic_lr", "alpha_lr", "learning_rate",
                                                      "noise_sigma", "actor_smoothing")),
    *(f"learner_node.{key}" for key in ("batch_size", "updates_per_step", "checkpoint_every", "snapshot_every",
                                        "torch_threads", "tensorboard")),
    "learner_node.buffer_capacity",  # larger only, before the buffer is full (ReplayBuffer.load_state_dict)
})


def resumed_config(saved: Mapping[str, Any], overrides: Mapping[str, Any], source: str = "checkpoint") -> Config:
    """A checkpoint's config with ``overrides`` on top; a key outside ``RESUMABLE_KEYS`` may only repeat its
    saved value (a resume keeps the run's networks and data, and an unchanged key on the command line is harmless)."""
    config = config_from_dict(saved, overrides, source=source)  # unknown keys and bad values: the schema's message
    for dotted, value in overrides.items():
        if dotted not in RESUMABLE_KEYS and _value_at(saved, dotted) != value:
            raise ValueError(f"{source}: a resumed run keeps {dotted!r} ({_value_at(saved, dotted)!r}); "
                             f"a resume may change only {', '.join(sorted(RESUMABLE_KEYS))}")
    return config


def _value_at(data: Mapping[str, Any], dotted: str) -> Any:
    """The value at ``node.key[.subkey]`` of a ROS-params-shaped dict, None where absent."""
    node, *keys = dotted.split(".")
    value: Any = data.get(node, {}).get("ros__parameters", {}) if isinstance(data.get(node), Mapping) else {}
    for key in keys:
        value = value.get(key) if isinstance(value, Mapping) else None
    return value


def validate_node_params(section: str, values: Mapping[str, Any], source: str = "parameters") -> NodeParams:
    """A node's own parameters (``NODE_PARAMS[section]``), with the same messages as the run keys."""
    try:
        return NODE_PARAMS[section].model_validate(dict(values))
    except ValidationError as error:
        raise ValueError(describe_errors(error, source, prefix=section)) from None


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


_TYPE_WORDS = {"int": "an integer", "float": "a number", "bool": "true or false", "string": "a string",
               "dict": "a mapping", "list": "a list", "finite_number": "finite"}


def describe_errors(error: ValidationError, source: str, prefix: str | None = None) -> str:
    """pydantic's errors as ``source: learner_node.batch_size must be >= 1, got 0`` (one per key, '; ')."""
    lines = []
    for item in error.errors():
        ctx = item.get("ctx") or {}
        if item["type"] == "inconsistent":
            lines.append(f"{ctx['key']} {ctx['message']}")
            continue
        loc = [str(p) for p in item["loc"]]
        key = ".".join([prefix, *loc] if prefix else loc)
        lines.append(f"{key} {_explain(item, key, prefix)}")
    return f"{source}: {'; '.join(lines)}"


def _explain(item: Any, key: str, prefix: str | None) -> str:
    kind, ctx, got = item["type"], item.get("ctx") or {}, f", got {item['input']!r}"
    if kind == "extra_forbidden":
        section = key.rsplit(".", 1)[0]
        if "." not in key:
            return f"is an unknown section; valid: {', '.join(SECTIONS)}"
        model = NODE_PARAMS[prefix] if prefix else SECTIONS.get(section)
        return "is an unknown key" + (f"; valid: {', '.join(model.model_fields)}" if model else "")
    bounds = {"greater_than_equal": (">=", "ge"), "greater_than": (">", "gt"), "less_than_equal": ("<=", "le"),
              "less_than": ("<", "lt")}
    if kind in bounds:
        op, name = bounds[kind]
        return f"must be {op} {ctx[name]}{got}"
    if kind == "literal_error":
        return f"must be one of {ctx['expected']}{got}"
    if kind == "string_pattern_mismatch":
        return f"must match {ctx['pattern']}{got}"
    word = _TYPE_WORDS.get(kind.removesuffix("_type"))
    if word:
        return f"must be {word}{got}"
    return f"{item['msg']}{got}"


# ------------------------------------------------------------------------------------------ agent hyperparameters


def _check_agent_params(agent: str, params: Mapping[str, Any]) -> None:
    """Each ``agent_params`` entry against the agent's Config dataclass: name, type, and the ranges the
    names imply (learning rates and sigmas > 0, gamma and tau in [0, 1])."""
    from kuka_rl.agents import AGENTS, make_config

    cls = AGENTS[agent].Config
    hints = typing.get_type_hints(cls)
    for key, value in params.items():
        name = f"learner_node.agent_params.{key}"
        if key not in hints:
            valid = ", ".join(f.name for f in dataclasses.fields(cls))
            _inconsistent(name, f"is not a {agent} hyperparameter; valid: {valid}")
        _check_agent_value(name, key, value, hints[key])
    try:
        make_config(agent, **params)
    except (TypeError, ValueError) as error:
        _inconsistent("learner_node.agent_params", f"is invalid: {error}")


def _check_agent_value(name: str, key: str, value: Any, hint: Any) -> None:
    if typing.get_origin(hint) is tuple and typing.get_args(hint)[0] is float:
        if not (isinstance(value, list | tuple) and all(isinstance(v, float) and math.isfinite(v) for v in value)):
            # floats only: a ROS params file refuses a list that mixes 1 and 0.05, so every node would fail at start
            _inconsistent(name, f"must be a list of finite floats (write 1.0, not 1), got {value!r}")
        if key == "input_scale" and not all(v > 0 for v in value):
            _inconsistent(name, f"must be > 0 in every column, got {value!r}")
        return
    if typing.get_origin(hint) is tuple:
        if not (isinstance(value, list | tuple) and value and all(
                isinstance(v, int) and not isinstance(v, bool) and v >= 1 for v in value)):
            _inconsistent(name, f"must be a non-empty list of positive integers, got {value!r}")
        return
    try:
        TypeAdapter(hint).validate_python(value, strict=True)
    except ValidationError:
        _inconsistent(name, f"must be of type {getattr(hint, '__name__', str(hint))}, got {value!r}")
    if isinstance(value, int | float) and not isinstance(value, bool):
        if not math.isfinite(value):
            _inconsistent(name, f"must be finite, got {value!r}")
        if key.endswith(("_lr", "learning_rate", "sigma")) and key != "noise_sigma" and not value > 0:
            _inconsistent(name, f"must be > 0, got {value!r}")
        if key in ("gamma", "tau") and not 0.0 <= value <= 1.0:
            _inconsistent(name, f"must lie in [0, 1], got {value!r}")
        if key == "noise_sigma" and value < 0:
            _inconsistent(name, f"must be >= 0, got {value!r}")


#: the footprint controller's inputs (kuka_rl.envs.scripted), in the order networks.ResidualActor reads them
RESIDUAL_FOOTPRINT_FEATURES = ("footprint_dx", "footprint_dy", "footprint_axis_sin2", "footprint_axis_cos2")


def agent_kwargs(config: Config) -> dict[str, Any]:
    """``agent_params`` with lists turned into tuples, ready for ``make_agent``; with ``normalize_features``, the
    input normalization of the agent's observation (the features, then HER's goal)."""
    params = {k: tuple(v) if isinstance(v, list) else v for k, v in config.learner.agent_params.items()}
    if config.learner.normalize_features:
        params["input_shift"], params["input_scale"] = feature_normalization(agent_feature_names(config))
    names = sim_feature_names(config) if params.get("residual") else ()
    if "footprint_dx" in names:  # the residual corrects the burn-in's controller
        params["residual_footprint_columns"] = tuple(names.index(n) for n in RESIDUAL_FOOTPRINT_FEATURES)
    return params


def sim_feature_names(config: Config) -> tuple[str, ...]:
    """The observation features the config's sim (env or sim_node + actor) produces, in order."""
    return feature_names(config.sim.include_object_yaw, config.sim.include_object_footprint,
                         config.sim.include_object_silhouette, config.sim.include_object_height,
                         config.sim.include_object_heightmap)


def agent_feature_names(config: Config) -> tuple[str, ...]:
    """The agent's observation columns: the sim's features, then HER's goal (the relative position)."""
    from kuka_rl.replay.her import goal_feature_names

    her_goal = goal_feature_names(config.sim.height_hack) if config.learner.her else ()
    return sim_feature_names(config) + her_goal


def method_config_path(method: str) -> Path:
    """``config/<method>.yaml`` in the source tree (read on ``config/base.yaml``, see ``config_layers``)."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; valid: {', '.join(METHODS)}")
    return CONFIG_DIR / f"{method}.yaml"
