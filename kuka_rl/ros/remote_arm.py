"""``RemoteArm``: one arm's topics as a Gymnasium-style env, so ``rollout`` drives a real or simulated arm.

The lock-step protocol of kuka_rl/ros/contract.py lives here and nowhere else:

- ``reset()`` waits until the arm is on the graph (reset service ready, ``ee_cmd`` matched, the
  answer topics published), calls ``reset_episode`` and waits for ``gripper_pose``, ``object_pose`` and
  ``episode_status`` stamped with the stamp its response names;
- ``step(action)`` publishes ``ee_cmd`` with a fresh stamp (strictly increasing) and waits for the three
  answers carrying that stamp.

With ``include_object_footprint`` ``object_footprint`` is a fourth answer, awaited and checked like the others;
with ``include_object_silhouette`` also ``object_silhouette``, with ``include_object_heightmap`` ``object_cloud``.

Observations are composed by ``kuka_rl.task.compose_features``, the in-process env's function. Every
wait ends after ``timeout_s`` with ``ArmTimeout``; a failed or malformed reset raises ``ArmResetFailed``;
malformed answers are passed to ``on_reject(topic, reason, detail)`` and otherwise ignored. A reset or
answer that breaks a MUST of the driver contract (``kuka_rl.ros.driver_rules``, checked by ``rules``)
raises ``DriverRuleViolation`` naming the rule, after ``on_reject(topic, rule id, detail)``. Callbacks
fill the inbox on the executor's thread; ``reset``/``step`` block on another thread (the actor's
episode loop), the nav2_simple_commander pattern.

Hostile answers cannot stall it: every answer topic is size-checked before it is deserialized
(``contract.MAX_BYTES``); an answer or reset stamped further ahead of this node's clock than
``future_tolerance_s`` is refused (``future_stamp``); answers not newer than the last one used are
dropped (they can never be awaited again); and when the inbox is full the answer whose stamp is
farthest from the clock goes first, never the one awaited, so a flood of decoys cannot evict the
real answers. Commands are stamped after the episode's reset stamp (sim_node refuses older ones).
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Collection
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PolygonStamped, PoseStamped, TwistStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState, PointCloud2
from std_srvs.srv import Trigger

from kuka_rl.config import Config
from kuka_rl.envs.objects import resolve_object_ids
from kuka_rl.ros import contract, qos
from kuka_rl.ros.driver_rules import DriverMonitor
from kuka_rl.ros.messages import (
    MessageRejected,
    action_to_twist,
    bounded_subscription,
    check_stamp,
    clip,
    cloud_from_msg,
    episode_status_from_msg,
    footprint_from_msg,
    footprint_top_z_from_msg,
    joint_state_from_msg,
    ns_to_stamp,
    pose_from_msg,
    silhouette_from_msg,
    stamp_to_ns,
)
from kuka_rl.task import compose_features, discrete_to_continuous, feature_names

INBOX_SIZE = 16  # answers kept while waiting for the one that matches
POLL_S = 0.01
MAX_RESET_RESPONSE_CHARS = 4096  # reset_episode's JSON is under 100 characters
ANSWER_KINDS = {"gripper": contract.GRIPPER_POSE, "object": contract.OBJECT_POSE, "status": contract.EPISODE_STATUS}
FOOTPRINT_KIND = "footprint"  # the fourth answer, with include_object_footprint
SILHOUETTE_KIND = "silhouette"  # with include_object_silhouette
CLOUD_KIND = "cloud"  # with include_object_heightmap
ANSWER_TYPES = {"gripper": PoseStamped, "object": PoseStamped, "status": DiagnosticArray,
                FOOTPRINT_KIND: PolygonStamped, SILHOUETTE_KIND: PolygonStamped, CLOUD_KIND: PointCloud2}


class ArmTimeout(TimeoutError):
    """The arm did not answer (or was not on the graph) within the timeout."""


class ArmResetFailed(RuntimeError):
    """``reset_episode`` answered with a failure or a malformed response."""


class ArmStopped(RuntimeError):
    """``close()`` was called while waiting."""


def features_from_messages(gripper: PoseStamped, obj: PoseStamped, step: int, include_object_yaw: bool,
                           footprint: np.ndarray | None = None, silhouette: np.ndarray | None = None,
                           object_top_z: float | None = None, cloud: np.ndarray | None = None) -> np.ndarray:
    """The observation of the in-process env, composed from the arm's messages (same function).

    ``footprint``: the corners of ``object_footprint`` (``footprint_from_msg``), None without the footprint;
    ``silhouette``: the hull of ``object_silhouette`` (``silhouette_from_msg``), None without it;
    ``object_top_z``: the footprint's height (``footprint_top_z_from_msg``), None without the height feature;
    ``cloud``: the points of ``object_cloud`` (``cloud_from_msg``), None without the height map.
    """
    gp, go = pose_from_msg(gripper)
    op, oo = pose_from_msg(obj)
    return compose_features(gp, go, op, oo, step, contract.MAX_EPISODE_STEPS, include_object_yaw, footprint,
                            silhouette, object_top_z, cloud)


def _parse_answer(kind: str, msg: Any) -> Any:
    """What the inbox keeps of a validated answer: the status, the footprint's (corners, height), the pose message."""
    if kind == "status":
        return episode_status_from_msg(msg)
    if kind == FOOTPRINT_KIND:
        return footprint_from_msg(msg), footprint_top_z_from_msg(msg)
    if kind == SILHOUETTE_KIND:
        return silhouette_from_msg(msg)
    if kind == CLOUD_KIND:
        return cloud_from_msg(msg)
    pose_from_msg(msg)
    return msg


class RemoteArm:
    """The arm in ``node``'s namespace. ``discrete``: actions are indices of the task's discrete table."""

    @classmethod
    def from_config(cls, node: Node, config: Config, *, on_reject: Callable[[str, str, str], None]) -> RemoteArm:
        """The arm a run config describes: its features and objects (sim_node), its waits (actor_node)."""
        sim = config.sim
        return cls(node, height_hack=sim.height_hack, discrete=config.discrete,
                   include_object_yaw=sim.include_object_yaw, timeout_s=config.actor.sim_timeout_s, on_reject=on_reject,
                   future_tolerance_s=config.actor.future_tolerance_s, object_ids=resolve_object_ids(sim.objects),
                   include_object_footprint=sim.include_object_footprint,
                   include_object_silhouette=sim.include_object_silhouette,
                   include_object_height=sim.include_object_height,
                   include_object_heightmap=sim.include_object_heightmap)

    def __init__(self, node: Node, *, height_hack: bool, discrete: bool, include_object_yaw: bool, timeout_s: float,
                 on_reject: Callable[[str, str, str], None], future_tolerance_s: float = 2.0,
                 object_ids: Collection[int] | None = None, include_object_footprint: bool = False,
                 include_object_silhouette: bool = False, include_object_height: bool = False,
                 include_object_heightmap: bool = False) -> None:
        self.node = node
        self.height_hack, self.discrete, self.include_object_yaw = height_hack, discrete, include_object_yaw
        self.include_object_footprint = bool(include_object_footprint)
        self.include_object_silhouette = bool(include_object_silhouette)
        self.include_object_height = bool(include_object_height)
        self.include_object_heightmap = bool(include_object_heightmap)
        self.feature_names = feature_names(include_object_yaw, self.include_object_footprint,
                                           self.include_object_silhouette, self.include_object_height,
                                           self.include_object_heightmap)
        #: the answers awaited per stamp: kind -> topic
        self.answer_kinds = dict(ANSWER_KINDS)
        if self.include_object_footprint:
            self.answer_kinds[FOOTPRINT_KIND] = contract.OBJECT_FOOTPRINT
        if self.include_object_silhouette:
            self.answer_kinds[SILHOUETTE_KIND] = contract.OBJECT_SILHOUETTE
        if self.include_object_heightmap:
            self.answer_kinds[CLOUD_KIND] = contract.OBJECT_CLOUD
        self.timeout_s = float(timeout_s)
        self.future_tolerance_s = float(future_tolerance_s)
        self.on_reject = on_reject
        self.episode_started = False  # a reset succeeded and the episode has not ended
        self.object_id = -1
        self._inbox: dict[int, dict[str, Any]] = {}
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._last_cmd_ns = -1  # also the current episode's reset stamp: commands must be newer
        self._used_ns = -1  # stamp of the last answer used: nothing at or before it is awaited again
        self._awaited_ns: int | None = None
        # the driver contract's checks (docs/real-robot.md): a broken MUST raises DriverRuleViolation
        self.rules = DriverMonitor(node.get_namespace(), on_reject, node.get_logger().warning, object_ids)
        for kind, topic in self.answer_kinds.items():
            bounded_subscription(node, ANSWER_TYPES[kind], topic, lambda m, k=kind: self._on_answer(k, m), qos.STATE,
                                 contract.MAX_BYTES[topic], lambda e, t=topic: self.on_reject(t, e.reason, str(e)))
        bounded_subscription(node, JointState, contract.JOINT_STATES, self._on_joints, qos.STATE,
                             contract.MAX_BYTES[contract.JOINT_STATES],
                             lambda e: self.on_reject(contract.JOINT_STATES, e.reason, str(e)))
        self._pub_cmd = node.create_publisher(TwistStamped, contract.EE_CMD, qos.COMMAND)
        self._reset_client = node.create_client(Trigger, contract.RESET_EPISODE)

    # ------------------------------------------------------------------------------ gym-style API

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """A new episode (the arm draws the scene: ``seed`` and ``options`` are not sent)."""
        self.episode_started = False
        deadline = time.monotonic() + self.timeout_s
        self._wait(self.connected, deadline, "sim not available (reset_episode service, ee_cmd, answer topics)")
        future = self._reset_client.call_async(Trigger.Request())
        try:
            self._wait(future.done, deadline, f"sim did not answer (resetting) within {self.timeout_s} s")
        except (ArmTimeout, ArmStopped):
            self._reset_client.remove_pending_request(future)
            raise
        stamp = self._parse_reset(future.result())
        self._last_cmd_ns = max(self._last_cmd_ns, stamp)
        status, obs = self._answer(stamp, deadline, "wait_obs")
        self.rules.check_reset(status, obs)
        self.episode_started = True
        return obs, {"object_id": self.object_id, "step": status.step}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self.discrete:
            continuous = np.asarray(discrete_to_continuous(int(action), self.height_hack), dtype=np.float64)
        else:
            continuous = np.asarray(action, dtype=np.float32).reshape(-1)
        stamp = max(self._now_ns(), self._last_cmd_ns + 1)
        self._last_cmd_ns = self._awaited_ns = stamp
        self._pub_cmd.publish(action_to_twist(continuous, self.height_hack, ns_to_stamp(stamp)))
        status, obs = self._answer(stamp, time.monotonic() + self.timeout_s, "wait_step")
        self.rules.check_step(continuous, status, obs)
        if status.done:
            self.episode_started = False
        info = {"object_id": self.object_id, "grasp_success": status.grasp_success, "step": status.step}
        return obs, float(status.reward), bool(status.done), False, info

    def connected(self) -> bool:
        """Reset service ready, ee_cmd matched and the answer topics published: nothing will be lost."""
        return (self._reset_client.service_is_ready() and self._pub_cmd.get_subscription_count() > 0
                and all(self.node.count_publishers(t) > 0 for t in self.answer_kinds.values()))

    def close(self) -> None:
        """Ends any wait (``ArmStopped``): the node is shutting down."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()

    # ---------------------------------------------------------------------------------- internals

    def _wait(self, ready: Callable[[], bool], deadline: float, what: str) -> None:
        while not ready():
            if self._stop.is_set():
                raise ArmStopped(what)
            if time.monotonic() > deadline:
                raise ArmTimeout(what)
            self._stop.wait(POLL_S)

    def _now_ns(self) -> int:
        return self.node.get_clock().now().nanoseconds

    def _parse_reset(self, response: Any) -> int:
        reason = "response"
        try:
            if len(response.message) > MAX_RESET_RESPONSE_CHARS:
                reason = "oversize"
                raise ValueError(f"response of {len(response.message)} characters, at most "
                                 f"{MAX_RESET_RESPONSE_CHARS} accepted")
            info = json.loads(response.message)
            if not response.success:
                raise ValueError(clip(info.get("error", "reset failed")))
            stamp = int(info["stamp"]["sec"]) * 1_000_000_000 + int(info["stamp"]["nanosec"])
            self.object_id = int(info["object_id"])
            reason = "future_stamp"
            check_stamp(stamp, self._now_ns(), self.future_tolerance_s, "reset")
        except Exception as error:  # malformed, failed or future-stamped reset
            detail = clip(error)
            self.on_reject(contract.RESET_EPISODE, reason, detail)
            raise ArmResetFailed(f"reset_episode failed: {detail}") from None
        self.rules.check_reset_response(info, stamp, self._used_ns)
        self._awaited_ns = stamp
        return stamp

    def _answer(self, stamp: int, deadline: float, state: str) -> tuple[Any, np.ndarray]:
        """Waits for the answers stamped ``stamp`` (one per kind); (episode status, features)."""
        with self._cond:
            while len(self._inbox.get(stamp, {})) < len(self.answer_kinds):
                remaining = deadline - time.monotonic()
                if self._stop.is_set():
                    raise ArmStopped(state)
                if remaining <= 0:
                    raise ArmTimeout(f"sim did not answer ({state}) within {self.timeout_s} s")
                self._cond.wait(min(remaining, 0.1))
            answer = self._inbox.pop(stamp)
            self._used_ns, self._awaited_ns = stamp, None
            for old in [k for k in self._inbox if k <= stamp]:
                del self._inbox[old]
        self.rules.check_answer(answer)
        status = answer["status"]
        corners, top_z = answer.get(FOOTPRINT_KIND, (None, None))
        return status, features_from_messages(answer["gripper"], answer["object"], status.step,
                                              self.include_object_yaw, corners, answer.get(SILHOUETTE_KIND),
                                              top_z if self.include_object_height else None,
                                              answer.get(CLOUD_KIND))

    def _on_answer(self, kind: str, msg: Any) -> None:
        stamp = stamp_to_ns(msg.header.stamp)
        topic = self.answer_kinds[kind]
        try:
            check_stamp(stamp, self._now_ns(), self.future_tolerance_s, topic)
            value = _parse_answer(kind, msg)
        except MessageRejected as error:
            self.on_reject(topic, error.reason, str(error))
            return
        self.rules.check_message(kind, msg)
        with self._cond:
            if stamp <= self._used_ns:
                return  # a late answer to a command already answered or given up: never awaited again
            self._inbox.setdefault(stamp, {})[kind] = value
            if len(self._inbox) > INBOX_SIZE:
                self._evict()
            self._cond.notify_all()

    def _evict(self) -> None:
        """Drops the answers whose stamps are farthest from the clock (decoys, leftovers), never the awaited."""
        now = self._now_ns()
        candidates = sorted((k for k in self._inbox if k != self._awaited_ns), key=lambda k: abs(k - now))
        while len(self._inbox) > INBOX_SIZE and candidates:
            del self._inbox[candidates.pop()]

    def _on_joints(self, msg: JointState) -> None:
        try:
            joint_state_from_msg(msg)
            self.rules.check_joints(list(msg.name))
        except MessageRejected as error:
            self.on_reject(contract.JOINT_STATES, error.reason, str(error))
