"""ROS parameters of the nodes, declared with descriptors from the config schema (kuka_rl.config).

Every node takes ``config`` (path of a params YAML such as config/ddpg_per_ger.yaml; "" = the schema
defaults) and declares each key of its own section as a parameter whose default is the file's value;
``--ros-args --params-file FILE`` and ``-p key:=value`` override them as usual. The whole run is then
validated by ``kuka_rl.config.config_from_dict`` (the same checks as ``kuka_rl train``), so a bad
value fails on start with a message naming the key. ``agent_params`` (a nested mapping) comes from
the ``config`` file, and nested ``agent_params.<key>`` entries of a params file or ``-p`` override it.
A node that needs other nodes' sections (actor_node: the agent and the observation layout) requires
``config``.

Typical start (what the launcher does)::

    actor_node --ros-args -r __ns:=/arm0 --params-file config/ddpg.yaml -p config:=config/ddpg.yaml
"""

from __future__ import annotations

import array
import dataclasses
import inspect
import re
from pathlib import Path
from typing import Any

import yaml
from rcl_interfaces.msg import ParameterDescriptor

from kuka_rl.config import SECTIONS, Config, config_from_dict


class ParameterError(ValueError):
    """Invalid node parameters: the node logs it and exits with status 2."""


def _field_comments(cls: type) -> dict[str, str]:
    """``name: type = default  # comment`` lines of a config dataclass -> {name: comment}."""
    out: dict[str, str] = {}
    try:
        source = inspect.getsource(cls)
    except OSError:  # pragma: no cover
        return out
    for match in re.finditer(r"^\s+(\w+): [^=\n]+=[^#\n]*#\s*(.+)$", source, re.MULTILINE):
        out[match.group(1)] = match.group(2).strip()
    return out


def declare(node: Any, name: str, default: Any, description: str, *, read_only: bool = True) -> Any:
    """Declares one parameter (dynamically typed: the value is validated by the node) and returns its value."""
    descriptor = ParameterDescriptor(description=description, read_only=read_only, dynamic_typing=True)
    value = node.declare_parameter(name, default, descriptor).value
    return list(value) if isinstance(value, array.array | tuple) else value


def _node_key(key: Any) -> str:
    """``/**/sim_node`` or ``/arm0/sim_node`` (params-file keys for namespaced nodes) -> ``sim_node``."""
    return str(key).rstrip("/").rsplit("/", 1)[-1]


def load_file(path: str) -> dict[str, Any]:
    if not path:
        return {}
    p = Path(path)
    if not p.is_file():
        raise ParameterError(f"parameter 'config': file {path!r} does not exist")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as error:
        raise ParameterError(f"parameter 'config': {path!r} is not valid YAML: {error}") from None
    if not isinstance(data, dict):
        raise ParameterError(f"parameter 'config': {path!r} must hold a mapping of node sections")
    return {_node_key(k): v for k, v in data.items()}


def declare_config(node: Any, section: str, *, require_file: bool = False) -> Config:
    """Declares ``config`` and the section's keys; returns the validated run config."""
    path = declare(node, "config", "", "params YAML of the run (all node sections); '' = schema defaults")
    if require_file and not path:
        raise ParameterError(f"parameter 'config' is required: {section} reads the other node sections of the "
                             "run's params file (-p config:=config/<method>.yaml)")
    data = load_file(str(path))
    cls = SECTIONS[section]
    node_section = data.get(section)
    file_values = (node_section.get("ros__parameters") or {}) if isinstance(node_section, dict) else {}
    comments = _field_comments(cls)
    overrides: dict[str, Any] = {}
    given = list(getattr(node, "_parameter_overrides", {}))  # names set by --params-file / -p
    for f in dataclasses.fields(cls):
        description = f"{section}.{f.name}: {comments.get(f.name, f.name)}"
        default = file_values.get(f.name, f.default if f.default is not dataclasses.MISSING else None)
        if f.default is dataclasses.MISSING:  # a mapping (agent_params): the file's, plus nested overrides
            for name in sorted(n for n in given if n.startswith(f.name + ".")):
                overrides[f"{section}.{name}"] = declare(node, name, None, f"{description} ({name})")
            continue
        value = declare(node, f.name, default, description)
        overrides[f"{section}.{f.name}"] = value
    try:
        return config_from_dict(data, overrides, source=str(path) or "parameters")
    except ValueError as error:
        raise ParameterError(str(error)) from None
