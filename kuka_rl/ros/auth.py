"""The run key: optional HMAC-SHA256 authentication of ``/episodes`` and ``/policy_weights``.

A graph that spans hosts is reachable by anyone on the network who joins its DDS domain. With a run
key (a file only its owner can read, mode 0600, the same on every host) the learner accepts only
episodes, and the actors only weights, that carry a valid tag made with that key. The key never
travels on the graph: the nodes get the file's path (``run_key_file``), not the key.

The tag is HMAC-SHA256 over a domain name (what the message is, so a tag of one kind never fits
another) and each part's length and bytes (``tag``); ``verify`` compares in constant time.
No ROS import: the launcher makes and checks key files too.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import stat
from collections.abc import Iterable
from pathlib import Path

KEY_MIN_CHARS = 32  # the launcher writes 64 hex digits (32 random bytes)
TAG_HEX_CHARS = 64  # SHA-256


class RunKeyError(ValueError):
    """A run key file that is missing, readable by others, or too short."""


def make_run_key(path: str | Path) -> Path:
    """Writes a new random key to ``path`` (mode 0600, created exclusively: an existing file is kept)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as out:
        out.write(secrets.token_hex(32) + "\n")
    return path


def read_run_key(path: str | Path) -> bytes:
    """The key in ``path``: a regular file, not readable or writable by group or others, with at least
    ``KEY_MIN_CHARS`` characters (surrounding whitespace stripped)."""
    path = Path(path)
    try:
        info = path.stat()
    except OSError as error:
        raise RunKeyError(f"run key file {str(path)!r} cannot be read: {error.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        raise RunKeyError(f"run key file {str(path)!r} is not a regular file")
    if info.st_mode & 0o077:
        raise RunKeyError(f"run key file {str(path)!r} has mode {stat.S_IMODE(info.st_mode):04o}: others can read "
                          f"it; chmod 600 {path}")
    key = path.read_bytes().strip()
    if len(key) < KEY_MIN_CHARS:
        raise RunKeyError(f"run key file {str(path)!r} holds {len(key)} characters, at least {KEY_MIN_CHARS} needed "
                          "(the launcher writes 64 hex digits)")
    return key


def tag(key: bytes, domain: bytes, parts: Iterable[bytes]) -> str:
    """Hex HMAC-SHA256 of ``domain`` and ``parts``, each prefixed by its length (no two splits collide)."""
    mac = hmac.new(key, digestmod=hashlib.sha256)
    for part in (domain, *parts):
        mac.update(len(part).to_bytes(8, "big"))
        mac.update(part)
    return mac.hexdigest()


def verify(key: bytes, domain: bytes, parts: Iterable[bytes], tag_hex: str) -> bool:
    return hmac.compare_digest(tag(key, domain, parts), tag_hex)


def node_run_key(path: str) -> bytes | None:
    """A node's ``run_key_file`` parameter: the key, None for '' (no authentication), or a ``ParameterError``."""
    from kuka_rl.ros.params import ParameterError

    try:
        return read_run_key(path) if path else None
    except RunKeyError as error:
        raise ParameterError(f"parameter 'run_key_file': {error}") from None
