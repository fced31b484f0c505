"""Exactly-once episodes between actors and the learner, across network cuts and learner restarts.

DDS's reliable QoS retransmits only while both ends stay matched: a cut longer than the participants'
lease (Fast DDS: 20 s) unmatches them and what was in flight is gone. So delivery is end to end:

- ``Outbox`` (actor_node): every finished episode is kept until the learner acknowledges its seq; one not
  acknowledged ``resend_after_s`` after it was sent goes again, and all of them go again at once when the
  learner is matched anew (after a cut) or answers from a new session (a restarted learner). An outbox
  full of unacknowledged episodes drops its oldest and counts it lost (``outbox_full``); episodes still
  unacknowledged when the learner says its budget is done are counted ``learner_done``.
- ``AckSender`` (learner_node): after an episode is on disk (kuka_rl.training.episode_log) and in the
  buffer, its stream's stored seqs go out on ``/episode_acks`` (kuka_rl.ros.messages.Acks); a duplicate
  (a resend the learner already had) is dropped, counted, and acknowledged again. Every stream's acks are
  repeated every ``refresh_s``, so a lost ack costs one resend at most; at the end ``done`` goes to all.

No ROS here: both classes take callables, so they are tested without a graph.
"""

from __future__ import annotations

import bisect
import time
from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping

from kuka_rl.ros.messages import ALL_STREAMS, Acks
from kuka_rl.training.episode import Episode


class Outbox:
    """An actor's episodes until they are acknowledged. ``due`` says what to (re)send now, ``sent`` records
    a send, ``acknowledge`` removes what the learner has stored."""

    def __init__(self, capacity: int, resend_after_s: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.capacity, self.resend_after_s, self.clock = capacity, resend_after_s, clock
        self.pending: OrderedDict[int, list] = OrderedDict()  # seq -> [episode, last send time or None, sends]
        self.first_sends = self.resends = self.acked = 0
        self.lost: dict[str, int] = {}
        self.learner: str | None = None  # the session whose acks came last
        self.learner_done = False

    def __len__(self) -> int:
        return len(self.pending)

    def add(self, episode: Episode) -> None:
        if len(self.pending) >= self.capacity:
            self.pending.popitem(last=False)
            self._lose("outbox_full", 1)
        self.pending[episode.seq] = [episode, None, 0]

    def due(self, limit: int) -> list[Episode]:
        """Up to ``limit`` episodes, oldest first: never sent, or sent ``resend_after_s`` ago and unacknowledged."""
        now, out = self.clock(), []
        for episode, last, _ in self.pending.values():
            if last is None or now - last >= self.resend_after_s:
                out.append(episode)
                if len(out) >= limit:
                    break
        return out

    def sent(self, episode: Episode) -> None:
        entry = self.pending.get(episode.seq)
        if entry is None:
            return
        if entry[2]:
            self.resends += 1
        else:
            self.first_sends += 1
        entry[1], entry[2] = self.clock(), entry[2] + 1

    def rematch(self) -> None:
        """The learner is reachable anew: everything unacknowledged is due at once."""
        for entry in self.pending.values():
            entry[1] = None

    def acknowledge(self, acks: Acks) -> int:
        """Removes the seqs ``acks`` covers; a new learner session triggers ``rematch``. Returns how many."""
        if acks.learner != self.learner:
            if self.learner is not None:
                self.rematch()
            self.learner = acks.learner
        starts = [start for start, _ in acks.ranges]
        covered = [seq for seq in self.pending if _covered(seq, starts, acks.ranges)]
        for seq in covered:
            del self.pending[seq]
        self.acked += len(covered)
        if acks.done and not self.learner_done:
            self.learner_done = True
            self._lose("learner_done", len(self.pending))
            self.pending.clear()
        return len(covered)

    def _lose(self, reason: str, count: int) -> None:
        if count:
            self.lost[reason] = self.lost.get(reason, 0) + count

    def counts(self) -> dict[str, object]:
        return {"episodes_sent": self.first_sends, "episodes_resent": self.resends, "episodes_acked": self.acked,
                "episodes_unacked": len(self.pending), "episodes_lost": dict(self.lost)}


def _covered(seq: int, starts: list[int], ranges: tuple[tuple[int, int], ...]) -> bool:
    i = bisect.bisect_right(starts, seq) - 1
    return i >= 0 and seq < ranges[i][1]


class AckSender:
    """Which acks learner_node publishes and when: ``note`` a stream that stored (or refused as duplicate) an
    episode; ``tick`` (a timer every ack period) sends the noted streams, and all of them every
    ``refresh_s``; ``finish`` (the budget is in) sends every stream's acks with ``done`` and one ``*`` for
    actors that have sent nothing yet, and from then on every refresh repeats them (a late actor hears it)."""

    def __init__(self, learner_session: str, publish: Callable[[Acks], None], now_ns: Callable[[], int],
                 refresh_s: float = 5.0, clock: Callable[[], float] = time.monotonic) -> None:
        self.session, self.publish, self.now_ns = learner_session, publish, now_ns
        self.refresh_s, self.clock = refresh_s, clock
        self.noted: set[str] = set()
        self.last_refresh = -float("inf")
        self.done = False

    def note(self, stream: str) -> None:
        self.noted.add(stream)

    def tick(self, ranges: Mapping[str, Iterable[Iterable[int]]]) -> int:
        """Publishes the due streams' acks (``ranges``: stream -> its stored [start, end) ranges); how many."""
        now = self.clock()
        if now - self.last_refresh >= self.refresh_s:
            self.last_refresh, streams = now, list(ranges)
        else:
            streams = [s for s in self.noted if s in ranges]
        self.noted.clear()
        for stream in streams:
            self._send(stream, ranges[stream], done=self.done)
        if self.done and len(streams) == len(ranges):
            self._send(ALL_STREAMS, (), done=True)
        return len(streams)

    def finish(self, ranges: Mapping[str, Iterable[Iterable[int]]]) -> None:
        self.done = True
        self.last_refresh = -float("inf")
        self.tick(ranges)

    def _send(self, stream: str, ranges: Iterable[Iterable[int]], done: bool) -> None:
        pairs = tuple((int(a), int(b)) for a, b in ranges)
        self.publish(Acks(self.session, stream, done, self.now_ns(), pairs))
