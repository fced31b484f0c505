"""The learner's write-ahead episode log: what was accepted since the last checkpoint survives a crash.

learner_node appends every episode it accepts to ``<out>/episodes.log`` before it stores or
acknowledges it (one ``write`` per episode, so a kill -9 after the call loses nothing; a power cut can
lose what the OS had not written yet). A checkpoint holds everything before it, so ``Learner.save``
empties the log; ``Learner.restore`` replays the records after the checkpoint's episode, through the same
``add_episode``, so after kill -9 and resume the buffer holds every accepted episode exactly once.

One record per episode::

    b"KEP1" | header length u32 | payload length u32 | crc32 of header+payload u32 | header | payload

``header``: JSON (``index`` = the learner's episode counter after this episode, ``actor_id``, ``session``,
``seq``, ``object_id``, ``final_rel``, ``steps``, ``obs_dim``, ``action_dim``); ``payload``: obs, action,
reward, next_obs, done as little-endian float32. A torn last record (the process died mid-write) fails its
length or CRC check: reading stops before it and opening the log cuts it off.
"""

from __future__ import annotations

import json
import os
import struct
import zlib
from pathlib import Path

import numpy as np

from kuka_rl.training.episode import Episode

MAGIC = b"KEP1"
_HEAD = struct.Struct("<4sIII")
MAX_HEADER_BYTES = 4096


class EpisodeLog:
    """``<out>/episodes.log``: ``append`` before storing, ``records`` to replay, ``clear`` after a checkpoint."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.torn_bytes = 0  # what opening cut off: the tail of a record the last process did not finish
        records, valid = _read(self.path)
        if self.path.exists() and self.path.stat().st_size > valid:
            self.torn_bytes = self.path.stat().st_size - valid
            os.truncate(self.path, valid)
        self._count = len(records)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)

    def __len__(self) -> int:
        return self._count

    def append(self, episode: Episode, index: int) -> None:
        """One record, written by one ``os.write`` before the call returns."""
        steps = len(episode)
        header = json.dumps({
            "index": int(index), "actor_id": episode.actor_id, "session": episode.session, "seq": int(episode.seq),
            "object_id": int(episode.object_id), "final_rel": [float(v) for v in episode.final_rel],
            "steps": steps, "obs_dim": int(episode.obs.shape[1]), "action_dim": int(episode.action.shape[1]),
        }).encode()
        payload = b"".join(np.ascontiguousarray(a, dtype="<f4").tobytes() for a in (
            episode.obs, episode.action, episode.reward, episode.next_obs, episode.done))
        crc = zlib.crc32(header + payload)
        os.write(self._fd, _HEAD.pack(MAGIC, len(header), len(payload), crc) + header + payload)
        self._count += 1

    def records(self) -> list[tuple[int, Episode]]:
        """(index, episode) of every complete record, in the order they were written."""
        return _read(self.path)[0]

    def clear(self) -> None:
        """Empties the log: called once a checkpoint holding every record is on disk."""
        os.ftruncate(self._fd, 0)
        self._count = 0

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def _read(path: Path) -> tuple[list[tuple[int, Episode]], int]:
    """The complete records of ``path`` and the byte length they span (the rest is a torn record)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return [], 0
    records, at = [], 0
    while at + _HEAD.size <= len(data):
        magic, header_len, payload_len, crc = _HEAD.unpack_from(data, at)
        start, end = at + _HEAD.size, at + _HEAD.size + header_len + payload_len
        if magic != MAGIC or header_len > MAX_HEADER_BYTES or end > len(data) or zlib.crc32(data[start:end]) != crc:
            break
        records.append(_decode(data[start:start + header_len], data[start + header_len:end]))
        at = end
    return records, at


def _decode(header_bytes: bytes, payload: bytes) -> tuple[int, Episode]:
    h = json.loads(header_bytes)
    t, o, a = h["steps"], h["obs_dim"], h["action_dim"]
    values = np.frombuffer(payload, dtype="<f4").astype(np.float32)
    sizes = [t * o, t * a, t, t * o, t]
    obs, action, reward, next_obs, done = np.split(values, np.cumsum(sizes)[:-1])
    episode = Episode(obs=obs.reshape(t, o), action=action.reshape(t, a), reward=reward,
                      next_obs=next_obs.reshape(t, o), done=done, object_id=int(h["object_id"]),
                      final_rel=np.asarray(h["final_rel"], dtype=np.float64), actor_id=h["actor_id"],
                      seq=int(h["seq"]), session=h["session"])
    return int(h["index"]), episode
