"""QoS profiles of the contract (``kuka_rl.ros.contract.Endpoint.qos`` names one of them).

- ``state`` / ``command``: reliable, volatile, keep last 10: lock-step traffic, one message per step.
- ``episodes``: reliable, volatile, keep last 1000: whole episodes (a few KB) must not be lost while the
  learner is busy; actor_node also waits for the learner's subscription before it sends.
- ``latched``: reliable, transient_local, keep last 1: the newest policy weights reach late joiners.
  ``LATCHED_READER`` (keep last 4) is the actor's side: with several publishers on the topic (the
  learner's refresh and anyone else) a depth of 1 would let one message overwrite another before the
  actor's callback sees it, so a forged message could hide the real one or go uncounted.
- ``acks``: reliable, volatile, keep last 200: one message per actor stream; lost ones are repeated (every
  stream's acks go out again every few seconds), so volatile is enough.
- ``clock``: reliable, keep last 1 (matches best-effort /clock subscribers too).
- ``status``: reliable, volatile, keep last 10.
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def _profile(depth: int, durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=durability)


STATE = _profile(10)
COMMAND = _profile(10)
EPISODES = _profile(1000)
LATCHED = _profile(1, DurabilityPolicy.TRANSIENT_LOCAL)
LATCHED_READER = _profile(4, DurabilityPolicy.TRANSIENT_LOCAL)
ACKS = _profile(200)
CLOCK = _profile(1)
STATUS = _profile(10)

PROFILES: dict[str, QoSProfile] = {
    "state": STATE, "command": COMMAND, "episodes": EPISODES, "latched": LATCHED, "acks": ACKS, "clock": CLOCK,
    "status": STATUS,
}


def describe(name: str) -> str:
    """One line for docs and tools: reliability, durability, history."""
    q = PROFILES[name]
    return f"{q.reliability.name.lower()}, {q.durability.name.lower()}, keep_last {q.depth}"
