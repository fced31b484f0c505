"""Checkpoints: agent tensors in safetensors, everything else in a JSON sidecar; no pickle.

A checkpoint is a directory::

    checkpoint.json                 sidecar: format, config, counters, GER fit, RNG states, file list + SHA-256
    agent-<tag>.safetensors         Agent.state_dict() (networks, targets, optimizers, agent RNGs)
    replay-<tag>.safetensors        optional: ReplayBuffer.state_dict() (numpy arrays)

Writes are atomic: each file goes to a temporary file in the same directory, is fsynced and moved into
place with ``os.replace``. The data files carry a fresh tag and the sidecar is written last, so the
sidecar is the commit point: a crash leaves either the old checkpoint or the new one, never a mix.
Files no longer named by the sidecar are removed afterwards, and so are temporary files that a killed
writer left behind (``remove_stale_temp_files``: at every save, and when ``kuka_rl launch`` starts on a
run directory). ``load_checkpoint`` checks that every
named file exists, has the recorded size and SHA-256, and parses; errors say which file is wrong.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import json
import os
import re
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.numpy import load_file as load_numpy
from safetensors.numpy import save as save_numpy_bytes
from safetensors.torch import load_file as load_torch
from safetensors.torch import save as save_torch_bytes

if TYPE_CHECKING:
    from kuka_rl.agents.base import Agent

FORMAT = "kuka_rl.checkpoint"
VERSION = 1
SIDECAR = "checkpoint.json"


class CheckpointError(ValueError):
    """A checkpoint that is missing, incomplete, corrupt or inconsistent."""


@dataclasses.dataclass
class Checkpoint:
    """What ``load_checkpoint`` returns. ``meta`` is the sidecar's JSON (config, counters, ger, rng, ...)."""

    path: Path
    meta: dict[str, Any]
    agent_state: dict[str, torch.Tensor]
    buffer_state: dict[str, np.ndarray] | None

    @property
    def config(self) -> dict[str, Any]:
        return self.meta["config"]

    @property
    def counters(self) -> dict[str, int]:
        return self.meta["counters"]


# --------------------------------------------------------------------------------- atomic writes


#: ``.<name>.<writer pid>.<random>.tmp`` (older files: ``.<name>.<random>.tmp``), see ``atomic_write_bytes``
_TEMP_FILE_RE = re.compile(r"^\.(?P<name>.+?)(?:\.(?P<pid>\d+))?\.[A-Za-z0-9_]+\.tmp$")


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temp file in the same dir, fsync, os.replace, fsync dir).

    The temp file's name carries the writer's pid, so ``remove_stale_temp_files`` can tell one that a
    killed process left behind from one that a live process is writing. An OSError names ``path``, not
    the temp file: that is the name the caller knows."""
    path = Path(path)
    if path.is_dir():  # os.replace would fail only after the whole write, naming the temp file
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp")
    except OSError as error:
        raise _naming(error, path) from error
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as error:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(error, OSError):
            raise _naming(error, path) from error
        raise
    _fsync_dir(path.parent)


def _naming(error: OSError, path: Path) -> OSError:
    """``error`` (same errno, so the same OSError subclass) about ``path`` instead of a temp file."""
    if error.errno is None:
        return error
    return OSError(error.errno, error.strerror, str(path))


def remove_stale_temp_files(directory: str | Path) -> list[Path]:
    """Removes the ``atomic_write_bytes`` temp files in ``directory`` whose writer is gone (killed during a
    save: a replay buffer's can be tens of MB); returns them. Temp files of live processes (this one's
    other threads included) are kept; so is everything else."""
    removed = []
    for path in Path(directory).glob(".*.tmp"):
        match = _TEMP_FILE_RE.match(path.name)
        if match is None or not path.is_file():
            continue
        pid = match.group("pid")
        if pid is not None and (int(pid) == os.getpid() or _process_alive(int(pid))):
            continue
        path.unlink(missing_ok=True)
        removed.append(path)
    return removed


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _json_safe(value: Any) -> Any:
    """Round-trips through JSON; raises CheckpointError naming what is not JSON-safe."""
    try:
        return json.loads(json.dumps(value, allow_nan=True))
    except TypeError as error:
        raise CheckpointError(f"checkpoint metadata is not JSON-serialisable: {error}") from None


# ------------------------------------------------------------------------------------------ save


def save_checkpoint(
    directory: str | Path,
    agent_state: Mapping[str, torch.Tensor],
    *,
    config: Mapping[str, Any],
    counters: Mapping[str, int],
    agent_hparams: Mapping[str, Any] | None = None,
    ger: Mapping[str, Any] | None = None,
    rng: Mapping[str, Any] | None = None,
    buffer_state: Mapping[str, np.ndarray] | None = None,
    buffer_meta: Mapping[str, Any] | None = None,
    extra: Mapping[str, Any] | None = None,
) -> Path:
    """Writes a checkpoint into ``directory`` (created if needed) and returns the sidecar path.

    ``agent_state`` is ``Agent.state_dict()``; ``buffer_state`` is ``ReplayBuffer.state_dict()`` (optional,
    stored in its own file); ``buffer_meta`` describes how to rebuild that buffer (class, capacity, ...).
    """
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    remove_stale_temp_files(directory)
    tag = f"{int(counters.get('episode', 0)):09d}-{time.time_ns() % 10**9:09d}"
    files: dict[str, dict[str, Any]] = {}

    agent_bytes = save_torch_bytes({k: v.detach().contiguous() for k, v in agent_state.items()})
    files["agent"] = _write_data(directory, f"agent-{tag}.safetensors", agent_bytes)
    if buffer_state is not None:
        arrays = {k: np.array(v, order="C") for k, v in buffer_state.items()}  # keeps 0-d arrays 0-d
        files["replay"] = _write_data(directory, f"replay-{tag}.safetensors", save_numpy_bytes(arrays))

    meta = {
        "format": FORMAT,
        "version": VERSION,
        "created_unix": time.time(),
        "files": files,
        "config": dict(config),
        "counters": {k: int(v) for k, v in counters.items()},
        "agent_hparams": dict(agent_hparams or {}),
        "ger": None if ger is None else dict(ger),
        "rng": dict(rng or {}),
        "buffer_meta": None if buffer_meta is None else dict(buffer_meta),
        "extra": dict(extra or {}),
    }
    meta = _json_safe(meta)
    sidecar = directory / SIDECAR
    atomic_write_bytes(sidecar, json.dumps(meta, indent=1, sort_keys=True).encode())
    keep = {SIDECAR, *(f["name"] for f in files.values())}
    for old in directory.glob("*.safetensors"):
        if old.name not in keep and old.name.startswith(("agent-", "replay-")):
            old.unlink(missing_ok=True)
    return sidecar


def _write_data(directory: Path, name: str, data: bytes) -> dict[str, Any]:
    atomic_write_bytes(directory / name, data)
    return {"name": name, "bytes": len(data), "sha256": _sha256(data)}


# ------------------------------------------------------------------------------------------ load


def resolve_checkpoint_dir(path: str | Path) -> Path:
    """Accepts a checkpoint directory, its sidecar file, or a run directory holding ``checkpoint/``."""
    path = Path(path)
    if path.is_file() and path.name == SIDECAR:
        return path.parent
    if (path / SIDECAR).is_file():
        return path
    if (path / "checkpoint" / SIDECAR).is_file():
        return path / "checkpoint"
    if not path.exists():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
    raise CheckpointError(f"no checkpoint in {str(path)!r}: {SIDECAR} is missing")


def load_checkpoint(path: str | Path, *, load_buffer: bool = True) -> Checkpoint:
    """Reads and validates a checkpoint; raises ``CheckpointError`` naming the missing or corrupt file."""
    directory = resolve_checkpoint_dir(path)
    sidecar = directory / SIDECAR
    try:
        meta = json.loads(sidecar.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CheckpointError(f"checkpoint sidecar {str(sidecar)!r} is unreadable or corrupt: {error}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise CheckpointError(f"{str(sidecar)!r} is not a kuka_rl checkpoint sidecar")
    if meta.get("version") != VERSION:
        raise CheckpointError(f"{str(sidecar)!r} has version {meta.get('version')!r}; this kuka_rl reads {VERSION}")
    _require_mappings(meta, ("files", "config", "counters"), sidecar)
    files = meta["files"]
    if "agent" not in files:
        raise CheckpointError(f"{str(sidecar)!r} names no agent file")

    agent_state = _read_data(directory, files["agent"], load_torch)
    buffer_state = None
    if load_buffer and "replay" in files:
        buffer_state = _read_data(directory, files["replay"], load_numpy)
    return Checkpoint(path=directory, meta=meta, agent_state=agent_state, buffer_state=buffer_state)


def _require_mappings(meta: Mapping[str, Any], keys: tuple[str, ...], sidecar: Path) -> None:
    """A hand-edited sidecar fails with its key named, not with an AttributeError deep in a loader."""
    for key in keys:
        if meta.get(key) is None:
            raise CheckpointError(f"{str(sidecar)!r} lacks {key!r}")
        if not isinstance(meta[key], Mapping):
            raise CheckpointError(f"{str(sidecar)!r}: {key!r} must be a mapping, got {meta[key]!r}"[:300])
    counters = meta.get("counters", {})
    if isinstance(counters, Mapping) and not all(isinstance(v, int) and not isinstance(v, bool)
                                                 for v in counters.values()):
        raise CheckpointError(f"{str(sidecar)!r}: 'counters' must hold integers, got {counters!r}"[:300])


def _read_data(directory: Path, entry: Mapping[str, Any], loader: Any) -> dict[str, Any]:
    if not isinstance(entry, Mapping):
        raise CheckpointError(f"a file entry in {str(directory)!r}'s sidecar must be a mapping, got {entry!r}"[:300])
    file = directory / str(entry.get("name", ""))
    if not file.is_file():
        raise CheckpointError(f"checkpoint file {str(file)!r} is missing")
    data = file.read_bytes()
    if len(data) != entry.get("bytes") or _sha256(data) != entry.get("sha256"):
        raise CheckpointError(
            f"checkpoint file {str(file)!r} is corrupt or does not belong to this checkpoint "
            f"(size/SHA-256 differ from {SIDECAR})"
        )
    try:
        return loader(str(file))
    except (SafetensorError, OSError, ValueError) as error:  # pragma: no cover - hash already matched
        raise CheckpointError(f"checkpoint file {str(file)!r} cannot be parsed: {error}") from None


def restore_agent(checkpoint: Checkpoint, device: str = "cpu") -> Any:
    """Rebuilds the agent from the sidecar's ``agent_hparams`` and loads its saved state."""
    agent = _agent_from_hparams(checkpoint.meta.get("agent_hparams"), checkpoint.path / SIDECAR, device)
    try:
        agent.load_state_dict(checkpoint.agent_state)
    except (KeyError, RuntimeError) as error:
        raise CheckpointError(f"agent state in {str(checkpoint.path)!r} does not fit agent {agent.name!r}: "
                              f"{error}") from None
    return agent


def _agent_from_hparams(hparams: Mapping[str, Any] | None, sidecar: Path, device: str = "cpu") -> Any:
    """A fresh agent as ``Agent.hparams()`` describes it (checkpoint and exported-policy sidecars)."""
    from kuka_rl.agents import make_agent

    hp = dict(hparams or {})
    if "name" not in hp:
        raise CheckpointError(f"{str(sidecar)!r} lacks agent_hparams")
    name, obs_dim, action_dim, seed = hp.pop("name"), hp.pop("obs_dim"), hp.pop("action_dim"), hp.pop("seed")
    return make_agent(name, obs_dim, action_dim, seed=seed, device=device, **hp)


# ------------------------------------------------------------------------------------ RNG helpers


def numpy_rng_state(rng: np.random.Generator) -> dict[str, Any]:
    """JSON-safe bit generator state (Python ints are exact in JSON via json's big-int support)."""
    return _json_safe(rng.bit_generator.state)


def set_numpy_rng_state(rng: np.random.Generator, state: Mapping[str, Any]) -> None:
    rng.bit_generator.state = dict(state)


def torch_rng_state() -> list[int]:
    return torch.get_rng_state().tolist()


def set_torch_rng_state(state: list[int]) -> None:
    torch.set_rng_state(torch.tensor(state, dtype=torch.uint8))


# ------------------------------------------------------------------------------- exported policies

POLICY_FORMAT = "kuka_rl.policy"
#: The trained policy shipped with the package (docs/results.md); ``kuka_rl evaluate --checkpoint shipped``.
SHIPPED_POLICY = Path(__file__).parent / "assets" / "shipped_policy.json"


def export_policy(checkpoint_path: str | Path, out: str | Path, *, extra: Mapping[str, Any] | None = None) -> Path:
    """Writes what acting needs (``Agent.policy_state_dict()``) as ``<out>.safetensors`` + ``<out>.json``.

    A shipped policy: the actor (or Q network) only, about a tenth of a training checkpoint, with the
    run's config, counters and GER fit in the sidecar so ``kuka_rl evaluate`` rebuilds the same env.
    Returns the sidecar path.
    """
    ckpt = load_checkpoint(checkpoint_path, load_buffer=False)
    return write_policy(out, restore_agent(ckpt), config=ckpt.config, counters=ckpt.counters,
                        agent_hparams=ckpt.meta.get("agent_hparams"), ger=ckpt.meta.get("ger"),
                        source=str(ckpt.path), extra=extra)


def write_policy(out: str | Path, agent: Agent, *, config: Mapping[str, Any], counters: Mapping[str, int],
                 agent_hparams: Mapping[str, Any] | None, ger: Mapping[str, Any] | None, source: str,
                 extra: Mapping[str, Any] | None = None) -> Path:
    """A policy file from a live agent (the learner's snapshots) or a checkpoint's (``export_policy``)."""
    out = Path(out)
    weights = out.with_suffix(".safetensors")
    data = save_torch_bytes(agent.policy_state_dict(), metadata={"format": POLICY_FORMAT})
    atomic_write_bytes(weights, data)
    meta = _json_safe({
        "format": POLICY_FORMAT,
        "version": VERSION,
        "file": {"name": weights.name, "bytes": len(data), "sha256": _sha256(data)},
        "config": dict(config),
        "counters": dict(counters),
        "agent_hparams": None if agent_hparams is None else dict(agent_hparams),
        "ger": None if ger is None else dict(ger),
        "source_checkpoint": source,
        "extra": dict(extra or {}),
    })
    sidecar = out.with_suffix(".json")
    atomic_write_bytes(sidecar, (json.dumps(meta, indent=1, sort_keys=True) + "\n").encode())
    return sidecar


def is_policy_file(path: str | Path) -> bool:
    """An exported policy's ``.json`` / ``.safetensors`` path (a checkpoint's own sidecar is not one)."""
    path = Path(path)
    return (path.suffix in (".json", ".safetensors") and path.name != SIDECAR
            and path.with_suffix(".json").is_file())


def load_policy(path: str | Path) -> tuple[dict[str, Any], Any]:
    """(sidecar, agent) from an exported policy's ``.json`` or ``.safetensors`` path; ``CheckpointError`` if bad."""
    sidecar = Path(path).with_suffix(".json")
    try:
        meta = json.loads(sidecar.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CheckpointError(f"policy sidecar {str(sidecar)!r} is unreadable or corrupt: {error}") from None
    if not isinstance(meta, dict) or meta.get("format") != POLICY_FORMAT or meta.get("version") != VERSION:
        raise CheckpointError(f"{str(sidecar)!r} is not a kuka_rl policy sidecar (format {POLICY_FORMAT} v{VERSION})")
    _require_mappings(meta, ("file", "config", "agent_hparams"), sidecar)
    if not isinstance(meta.get("counters", {}), Mapping):
        raise CheckpointError(f"{str(sidecar)!r}: 'counters' must be a mapping, got {meta['counters']!r}")
    state = _read_data(sidecar.parent, meta["file"], load_torch)
    agent = _agent_from_hparams(meta["agent_hparams"], sidecar)
    try:
        agent.load_policy_state_dict(state)
    except (KeyError, RuntimeError) as error:
        raise CheckpointError(f"policy weights in {str(sidecar)!r} do not fit agent {agent.name!r}: {error}") from None
    return meta, agent
