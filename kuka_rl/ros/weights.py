"""Which policy an actor follows: one learner session at a time (hostile-input defence of actor_node)."""

from __future__ import annotations

import time
from collections.abc import Callable

from kuka_rl.ros.messages import Weights


class WeightsFollower:
    """Which weights messages an actor takes: one learner session at a time, versions rising within it.

    The first session heard is followed; a message of another session is ``other_session`` until the
    followed one has been silent (no new stamp) for ``session_timeout_s``, then that session is adopted:
    a restarted or resumed learner (a new session, republishing every few seconds) takes over, a forged
    session cannot while the learner lives. Verdicts: ``adopt`` / ``load`` (decode and take it),
    ``alive`` (same version, newer stamp: the session lives), ``duplicate`` (a re-delivery: ignore),
    ``stale`` (an older stamp), ``version_regressed`` and ``other_session`` (count them).
    """

    def __init__(self, session_timeout_s: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.session_timeout_s, self.clock = session_timeout_s, clock
        self.session: str | None = None
        self.version, self.stamp_ns, self.heard = 0, -1, -float("inf")

    def verdict(self, weights: Weights) -> str:
        if weights.session != self.session:
            quiet = self.clock() - self.heard >= self.session_timeout_s
            return "adopt" if self.session is None or quiet else "other_session"
        if weights.stamp_ns == self.stamp_ns:
            return "duplicate"
        if weights.stamp_ns < self.stamp_ns:
            return "stale"
        if weights.version < self.version:
            return "version_regressed"
        return "load" if weights.version > self.version else "alive"

    def take(self, weights: Weights) -> None:
        """Records an adopted, loaded or alive message as the followed session's latest."""
        self.session, self.version, self.stamp_ns = weights.session, weights.version, weights.stamp_ns
        self.heard = self.clock()
