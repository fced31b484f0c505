"""Per-stream episode accounting of learner_node: duplicates, gaps, and bounded state under hostile input.

A stream is one actor process (``actor_id/session``). ``SeqRanges`` keeps the seqs received as a few
ranges (not an ever-growing set); ``EpisodeStreams`` caps the number of live streams.
"""

from __future__ import annotations

import bisect
import time
from collections.abc import Callable
from typing import Any

from kuka_rl.training.episode import Episode

MAX_SEQ_RANGES = 64  # per stream: received seqs as disjoint ranges, the closest ones merged beyond this
SEQS_LISTED = 1024  # the most recent seqs a stream lists in summary.json


class SeqRanges:
    """The seqs a stream has received as sorted disjoint [start, end) ranges, at most ``MAX_SEQ_RANGES``:
    beyond that the two ranges with the smallest gap merge (the gap's seqs then count as seen). Bounded
    whatever seqs a sender picks, and one forged huge seq costs the real ones nothing."""

    def __init__(self, ranges: list[list[int]] | None = None) -> None:
        self.ranges: list[list[int]] = []
        for start, end in ranges or []:
            self._cover(int(start), int(end))

    @property
    def starts(self) -> list[int]:
        return [r[0] for r in self.ranges]

    def __contains__(self, seq: int) -> bool:
        i = bisect.bisect_right(self.starts, seq) - 1
        return i >= 0 and seq < self.ranges[i][1]

    def add(self, seq: int) -> None:
        self._cover(seq, seq + 1)

    def _cover(self, start: int, end: int) -> None:
        kept, merged = [], [start, end]
        for r in self.ranges:
            if r[1] < merged[0] or r[0] > merged[1]:
                kept.append(r)
            else:
                merged = [min(r[0], merged[0]), max(r[1], merged[1])]
        bisect.insort(kept, merged)
        self.ranges = kept
        while len(self.ranges) > MAX_SEQ_RANGES:
            gaps = [self.ranges[i + 1][0] - self.ranges[i][1] for i in range(len(self.ranges) - 1)]
            i = gaps.index(min(gaps))
            self.ranges[i:i + 2] = [[self.ranges[i][0], self.ranges[i + 1][1]]]

    def recent(self, limit: int = SEQS_LISTED) -> list[int]:
        """The highest ``limit`` seqs covered, ascending."""
        out: list[int] = []
        for start, end in reversed(self.ranges):
            take = min(end - start, limit - len(out))
            out[:0] = range(end - take, end)
            if len(out) >= limit:
                break
        return out


class EpisodeStreams:
    """Per actor stream (``actor_id/session``): received, next expected seq, missing seqs, the seqs seen
    (``SeqRanges``). At most ``max_streams`` at once: a new stream takes the place of the least recently
    active one only if that one has been idle ``idle_s``; otherwise its episode is refused
    (``too_many_streams``), so fake sessions cannot grow the learner's state without bound. Retired
    streams' counts are kept in ``retired``."""

    def __init__(self, saved: dict[str, Any] | None = None, ranges: dict[str, list[list[int]]] | None = None,
                 retired: dict[str, int] | None = None, max_streams: int = 128, idle_s: float = 300.0,
                 clock: Callable[[], float] = time.monotonic, replayed: list[Episode] | None = None) -> None:
        self.max_streams, self.idle_s, self.clock = max_streams, idle_s, clock
        self.streams: dict[str, dict[str, Any]] = {}
        self.retired = {"streams": 0, "received": 0, "missing": 0, **(retired or {})}
        now = clock()
        for key, s in (saved or {}).items():
            saved_ranges = (ranges or {}).get(key)
            seqs = SeqRanges(saved_ranges if saved_ranges is not None else [[q, q + 1] for q in s.get("seqs", [])])
            self.streams[key] = {"received": s["received"], "next_seq": s["next_seq"], "missing": s["missing"],
                                 "seqs": seqs, "active": now}
        for episode in replayed or []:  # accepted after the saved state (``replayed`` by the episode log)
            self.accept(episode)

    def admit(self, episode: Episode) -> str | None:
        """None if the episode may be accepted, else the reject reason (``duplicate``, ``too_many_streams``);
        may retire an idle stream to make room."""
        return self._admit(episode.stream, episode.seq)

    def _admit(self, key: str, seq: int) -> str | None:
        stream = self.streams.get(key)
        if stream is not None:
            return "duplicate" if seq in stream["seqs"] else None
        if len(self.streams) < self.max_streams:
            return None
        oldest = min(self.streams, key=lambda k: self.streams[k]["active"])
        if self.clock() - self.streams[oldest]["active"] < self.idle_s:
            return "too_many_streams"
        self._retire(oldest)
        return None

    def refusal_detail(self, reason: str, key: str, seq: int) -> str:
        """What the log says of an ``admit`` / ``refuse`` reason."""
        if reason == "duplicate":
            return (f"episode {key} seq {seq} was already received (an actor resends what it saw no ack for: "
                    "acknowledged again, not kept twice)")
        return f"{self.max_streams} streams are active; a new one needs one idle for {self.idle_s:g} s"

    def _retire(self, key: str) -> None:
        s = self.streams.pop(key)
        self.retired["streams"] += 1
        self.retired["received"] += s["received"]
        self.retired["missing"] += s["missing"]

    def accept(self, episode: Episode) -> None:
        self._settle(episode.stream, episode.seq)["received"] += 1

    def refuse(self, key: str, seq: int) -> str | None:
        """Settles a seq whose episode was refused for its content (it would be refused again): it counts as
        seen, so it is acknowledged and neither resent nor missing. Returns ``admit``'s reason if it was
        already settled or there is no room for its stream (then nothing changes), else None."""
        reason = self._admit(key, seq)
        if reason is None:
            self._settle(key, seq)
        return reason

    def _settle(self, key: str, seq: int) -> dict[str, Any]:
        s = self.streams.setdefault(key, {"received": 0, "next_seq": 0, "missing": 0, "seqs": SeqRanges(),
                                          "active": 0.0})
        s["active"] = self.clock()
        s["seqs"].add(seq)
        if seq >= s["next_seq"]:
            s["missing"] += seq - s["next_seq"]
            s["next_seq"] = seq + 1
        else:
            s["missing"] -= 1  # a late arrival fills a gap
        return s

    @property
    def missing(self) -> int:
        return self.retired["missing"] + sum(s["missing"] for s in self.streams.values())

    def summary(self, with_seqs: bool = False) -> dict[str, dict[str, Any]]:
        """Per stream ``received``, ``next_seq``, ``missing`` (and ``seqs``: the most recent ``SEQS_LISTED``)."""
        keys = ("received", "next_seq", "missing")
        return {k: {**{f: s[f] for f in keys}, **({"seqs": s["seqs"].recent()} if with_seqs else {})}
                for k, s in self.streams.items()}

    def ranges(self) -> dict[str, list[list[int]]]:
        return {k: [list(r) for r in s["seqs"].ranges] for k, s in self.streams.items()}

    def counts(self) -> dict[str, int]:
        return {"live": len(self.streams), "retired": self.retired["streams"], "max": self.max_streams}
