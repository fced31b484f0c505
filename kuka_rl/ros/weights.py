"""Policy weights on the graph: ``WeightsPublisher`` (learner_node's side) and ``WeightsFollower``, which
policy an actor follows (one learner session at a time: the hostile-input defence of actor_node)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from kuka_rl.ros import contract, qos
from kuka_rl.ros.messages import MessageRejected, Weights, check_policy, decode_policy, weights_msg

REFUSED = ("other_session", "stale", "version_regressed")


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

    def check(self, weights: Weights) -> str:
        """``verdict``, with the refusals raised as ``MessageRejected`` (reason = the verdict)."""
        verdict = self.verdict(weights)
        if verdict in REFUSED:
            raise MessageRejected(verdict, f"version {weights.version} of learner session {weights.session}; "
                                  f"following session {self.session} at version {self.version}")
        return verdict

    def receive(self, weights: Weights, want_shapes: dict[str, tuple[int, ...]]) -> tuple[str, dict | None]:
        """``check``, then the decoded policy when it is to be loaded (``adopt``/``load``: names, shapes,
        finite values checked; else None). ``MessageRejected`` for a refusal or a bad payload."""
        verdict = self.check(weights)
        if verdict not in ("adopt", "load"):
            return verdict, None
        state = decode_policy(weights.payload)
        check_policy(state, want_shapes)
        return verdict, state

    def take(self, weights: Weights) -> None:
        """Records an adopted, loaded or alive message as the followed session's latest."""
        self.session, self.version, self.stamp_ns = weights.session, weights.version, weights.stamp_ns
        self.heard = self.clock()


class WeightsPublisher:
    """Publishes ``/policy_weights`` (latched) labelled with the learner ``session``, a version and a stamp,
    and republishes the latest version newly stamped when none went out for ``refresh_s``: the actors'
    sign that this session is alive. Thread-safe: the training thread and the refresh timer both publish,
    and stamps and versions rise together."""

    def __init__(self, node: Any, session: str, refresh_s: float, run_key: bytes | None) -> None:
        from std_msgs.msg import UInt8MultiArray

        self.node, self.session, self.refresh_s, self.run_key = node, session, refresh_s, run_key
        self.publisher = node.create_publisher(UInt8MultiArray, contract.POLICY_WEIGHTS, qos.LATCHED)
        self.latest: tuple[int, bytes] | None = None
        self.last_publish = -float("inf")
        self.lock = threading.Lock()
        node.create_timer(min(1.0, refresh_s), self.refresh)

    def publish(self, version: int, payload: bytes) -> None:
        with self.lock:
            self._publish_locked(version, payload)

    def _publish_locked(self, version: int, payload: bytes) -> None:
        self.latest, self.last_publish = (version, payload), time.monotonic()
        self.publisher.publish(weights_msg(payload, version, self.session, self.node.get_clock().now().nanoseconds,
                                           self.run_key))

    def refresh(self) -> None:
        with self.lock:
            if self.latest is not None and time.monotonic() - self.last_publish >= self.refresh_s:
                self._publish_locked(*self.latest)


def probe_action(agent: Any, obs_dim: int) -> list[float]:
    """The greedy action at a fixed observation (zeros): actor_status shows which policy is loaded."""
    action = agent.act(np.zeros(obs_dim, dtype=np.float32), explore=False)
    return [round(float(v), 6) for v in np.asarray(action, dtype=np.float64).reshape(-1)]
