"""ROS parameters of the nodes: typed descriptors generated from the config schema (kuka_rl.config).

``declare_node(node, section)`` declares, read-only and statically typed (``PARAMETER_INTEGER``,
``PARAMETER_DOUBLE``, ``PARAMETER_BOOL``, ``PARAMETER_STRING``, ``PARAMETER_*_ARRAY``), with the
schema's description, its range as ``IntegerRange`` / ``FloatingPointRange`` and its allowed values or
pattern as ``additional_constraints``:

- ``config``: the run's params file (e.g. config/ddpg_per_ger.yaml, read on the config/base.yaml beside
  it, ``kuka_rl.config.config_layers``; "" = the schema defaults). Namespaced keys (``/**/sim_node``) count
  as the plain node name;
- every key of the node's run section (``kuka_rl.config.SECTIONS``), and one ``agent_params.<name>`` per
  agent hyperparameter the run sets, typed from the agent's Config dataclass;
- the node's own keys (``kuka_rl.config.NODE_PARAMS``: learner_node's ``out``, sim_node's ``seed``, ...).

A parameter's value is the schema default, then the ``config`` file's, then ``--params-file`` / ``-p``
(several ``--params-file`` merge in order, as the config layers do). The whole run is validated by the
same schema as ``kuka_rl train``: a bad value, or an override that names no parameter of the node,
raises ``ParameterError`` naming the key before the node does anything. A node that needs the other
nodes' sections (actor_node: the agent and the observation layout) passes ``require_file=True``.

Typical start (what the launcher does; the /**/ copies reach nodes in any namespace)::

    actor_node --ros-args -r __ns:=/arm0 --params-file base_ns.yaml --params-file ddpg_ns.yaml \\
        -p config:=config/ddpg.yaml
"""

from __future__ import annotations

import array
import math
import types
import typing
from collections.abc import Mapping
from typing import Any, Literal

import annotated_types
from pydantic.fields import FieldInfo
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.parameter import Parameter

from kuka_rl.config import (
    NODE_PARAMS,
    SECTIONS,
    Config,
    NodeParams,
    config_from_dict,
    config_layers,
    merge_layers,
    read_params_file,
    validate_node_params,
)

_SECTION_FIELD = {"sim_node": "sim", "actor_node": "actor", "learner_node": "learner"}
_SCALAR_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
                 float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}
_ARRAY_TYPES = {bool: ParameterType.PARAMETER_BOOL_ARRAY, int: ParameterType.PARAMETER_INTEGER_ARRAY,
                float: ParameterType.PARAMETER_DOUBLE_ARRAY, str: ParameterType.PARAMETER_STRING_ARRAY}
_INT64 = (-(2**63), 2**63 - 1)


class ParameterError(ValueError):
    """Invalid node parameters: the node logs it and exits with status 2."""


# ------------------------------------------------------------------------------------------ descriptors


def ros_type(annotation: Any) -> int | None:
    """The ``ParameterType`` of a schema or dataclass annotation; None for a nested mapping."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin is Literal:
        return _SCALAR_TYPES[type(args[0])]
    if origin in (typing.Union, types.UnionType):  # Optional[X]: X (a ROS parameter cannot hold None)
        return ros_type(next(a for a in args if a is not type(None)))
    if origin in (list, tuple):
        return _ARRAY_TYPES[args[0]]
    if origin is dict or annotation is dict:
        return None
    return _SCALAR_TYPES[annotation]


def field_descriptor(key: str, field: FieldInfo) -> ParameterDescriptor:
    """The descriptor of one schema key (``key`` is the dotted name shown in the description)."""
    ptype = ros_type(field.annotation)
    constraints = []
    if typing.get_origin(field.annotation) is Literal:
        constraints.append("one of: " + ", ".join(str(v) for v in typing.get_args(field.annotation)))
    for meta in field.metadata:
        if getattr(meta, "pattern", None):
            constraints.append(f"matches {meta.pattern}")
    extra = field.json_schema_extra if isinstance(field.json_schema_extra, dict) else {}
    if extra.get("constraints"):
        constraints.append(str(extra["constraints"]))
    descriptor = ParameterDescriptor(type=ptype, description=f"{key}: {field.description}", read_only=True,
                                     additional_constraints="; ".join(constraints))
    _add_range(descriptor, ptype, field.metadata)
    return descriptor


def _add_range(descriptor: ParameterDescriptor, ptype: int, metadata: list[Any]) -> None:
    low = high = None
    low_open = high_open = False
    for meta in metadata:
        if isinstance(meta, annotated_types.Ge):
            low = meta.ge
        elif isinstance(meta, annotated_types.Gt):
            low, low_open = meta.gt, True
        elif isinstance(meta, annotated_types.Le):
            high = meta.le
        elif isinstance(meta, annotated_types.Lt):
            high, high_open = meta.lt, True
    if low is None and high is None:
        return
    if ptype == ParameterType.PARAMETER_INTEGER:
        descriptor.integer_range = [IntegerRange(
            from_value=_INT64[0] if low is None else int(low) + low_open,
            to_value=_INT64[1] if high is None else int(high) - high_open, step=1)]
    elif ptype == ParameterType.PARAMETER_DOUBLE:  # open bounds: the next double inside
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if low is None else math.nextafter(low, math.inf) if low_open else float(low),
            to_value=math.inf if high is None else math.nextafter(high, -math.inf) if high_open else float(high),
            step=0.0)]


def _agent_descriptor(agent: str, key: str, hint: Any) -> ParameterDescriptor:
    from kuka_rl.agents import AGENTS

    cls = AGENTS[agent].Config
    return ParameterDescriptor(
        type=ros_type(hint), read_only=True,
        description=f"learner_node.agent_params.{key}: {agent} hyperparameter ({cls.__name__}, "
                    f"kuka_rl/agents/{agent}.py)")


# ------------------------------------------------------------------------------------------ declaring


def declare_node(node: Any, section: str, *, require_file: bool = False) -> tuple[Config, NodeParams]:
    """Declares ``config``, the section's run keys and the node's own keys (typed, read-only); returns the
    validated run config and the node's own parameters. Raises ParameterError naming the key."""
    given = _given(node)
    config = _declare_run(node, section, given, require_file)
    own_model = NODE_PARAMS[section]
    source = _source(node, given)
    try:
        own = validate_node_params(section, {k: v for k, v in given.items() if k in own_model.model_fields}, source)
    except ValueError as error:
        raise ParameterError(str(error)) from None
    for key, field in own_model.model_fields.items():
        _declare(node, key, getattr(own, key), field_descriptor(f"{section}.{key}", field))
    unknown = sorted(n for n in given if not node.has_parameter(n) and not n.startswith("qos_overrides."))
    if unknown:
        valid = [*SECTIONS[section].model_fields, *own_model.model_fields]
        raise ParameterError(f"{source}: {section} has no parameter {unknown[0]!r}; valid: config, "
                             f"{', '.join(valid)} (agent hyperparameters: agent_params.<name>)")
    return config, own


def declare_config(node: Any, section: str, *, require_file: bool = False) -> Config:
    """``config`` and the section's run keys only, for a node with its own other parameters (an arm driver
    reading the run's sim_node section). kuka_rl's nodes call ``declare_node``."""
    return _declare_run(node, section, _given(node), require_file)


def _declare_run(node: Any, section: str, given: dict[str, Any], require_file: bool) -> Config:
    path = given.get("config", "")
    if not isinstance(path, str):
        raise ParameterError(f"parameter 'config' must be a string (a params file path), got {path!r}")
    _declare(node, "config", path, ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING, read_only=True,
        description="params YAML of the run (all node sections), read on the base.yaml beside it; '' = the "
                    "schema defaults"))
    if require_file and not path:
        raise ParameterError(f"parameter 'config' is required: {section} reads the other node sections of the "
                             "run's params file (-p config:=config/<method>.yaml)")
    schema = SECTIONS[section]
    overrides = {f"{section}.{name}": value for name, value in given.items()
                 if name.split(".", 1)[0] in schema.model_fields}
    try:
        config = config_from_dict(read_layers(path), overrides, source=_source(node, given))
    except ValueError as error:
        raise ParameterError(str(error)) from None
    values = getattr(config, _SECTION_FIELD[section])
    for key, field in schema.model_fields.items():
        if ros_type(field.annotation) is None:  # the nested mapping: one parameter per entry
            _declare_agent_params(node, config)
        else:
            _declare(node, key, getattr(values, key), field_descriptor(f"{section}.{key}", field))
    return config


def _declare_agent_params(node: Any, config: Config) -> None:
    from kuka_rl.agents import AGENTS

    agent = config.learner.agent
    hints = typing.get_type_hints(AGENTS[agent].Config)
    for key, value in config.learner.agent_params.items():
        if value is not None:  # null (the dataclass's "off") has no ROS value; the run config keeps it
            _declare(node, f"agent_params.{key}", value, _agent_descriptor(agent, key, hints[key]))


def _declare(node: Any, name: str, value: Any, descriptor: ParameterDescriptor) -> None:
    """Declares ``name`` with the validated ``value`` (overrides are already in it), typed as the descriptor."""
    if isinstance(value, list | tuple) and not value:  # an empty list has no element type: declare the type only
        node.declare_parameter(name, Parameter.Type(descriptor.type), descriptor, ignore_override=True)
        return
    node.declare_parameter(name, _as_type(value, descriptor.type), descriptor, ignore_override=True)


def _as_type(value: Any, ptype: int) -> Any:
    if ptype == ParameterType.PARAMETER_DOUBLE:
        return float(value)
    if ptype == ParameterType.PARAMETER_DOUBLE_ARRAY:
        return [float(v) for v in value]
    return list(value) if isinstance(value, tuple) else value


# ------------------------------------------------------------------------------------------ inputs


def _given(node: Any) -> dict[str, Any]:
    """Values set by ``--params-file`` / ``-p`` for this node (rclpy keeps them until they are declared)."""
    return {name: _python(p.value) for name, p in getattr(node, "_parameter_overrides", {}).items()}


def _python(value: Any) -> Any:
    return list(value) if isinstance(value, array.array | tuple) else value


def _source(node: Any, given: Mapping[str, Any]) -> str:
    path = given.get("config") or ""
    return f"parameters of {node.get_fully_qualified_name()}" + (f" (config {path})" if path else "")


def _node_key(key: Any) -> str:
    """``/**/sim_node`` or ``/arm0/sim_node`` (params-file keys for namespaced nodes) -> ``sim_node``."""
    return str(key).rstrip("/").rsplit("/", 1)[-1]


def read_layers(path: str) -> dict[str, Any]:
    """The run file ``path`` merged on its layers ({} for ""), node keys reduced to the node name."""
    if not path:
        return {}
    try:
        layers = [read_params_file(layer) for layer in config_layers(path)]
    except ValueError as error:
        raise ParameterError(f"parameter 'config': {error}") from None
    return merge_layers(*({_node_key(k): v for k, v in layer.items()} for layer in layers))
