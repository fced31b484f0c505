"""``RemoteArm``: one arm's topics as a Gymnasium-style env, so ``rollout`` drives a real or simulated arm.

The lock-step protocol of kuka_rl/ros/contract.py lives here and nowhere else:

- ``reset()`` waits until the arm is on the graph (reset service ready, ``ee_cmd`` matched, the three
  answer topics published), calls ``reset_episode`` and waits for ``gripper_pose``, ``object_pose`` and
  ``episode_status`` stamped with the stamp its response names;
- ``step(action)`` publishes ``ee_cmd`` with a fresh stamp (strictly increasing) and waits for the three
  answers carrying that stamp.

Observations are composed by ``kuka_rl.task.compose_features``, the in-process env's function. Every
wait ends after ``timeout_s`` with ``ArmTimeout``; a failed or malformed reset raises ``ArmResetFailed``;
malformed answers are passed to ``on_reject(topic, reason, detail)`` and otherwise ignored. Callbacks
fill the inbox on the executor's thread; ``reset``/``step`` block on another thread (the actor's
episode loop), the nav2_simple_commander pattern.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from kuka_rl.ros import contract, qos
from kuka_rl.ros.messages import (
    MessageRejected,
    action_to_twist,
    episode_status_from_msg,
    joint_state_from_msg,
    ns_to_stamp,
    pose_from_msg,
    stamp_to_ns,
)
from kuka_rl.task import compose_features, discrete_to_continuous, feature_names

INBOX_SIZE = 16  # answers kept while waiting for the one that matches
POLL_S = 0.01
ANSWER_KINDS = {"gripper": contract.GRIPPER_POSE, "object": contract.OBJECT_POSE, "status": contract.EPISODE_STATUS}


class ArmTimeout(TimeoutError):
    """The arm did not answer (or was not on the graph) within the timeout."""


class ArmResetFailed(RuntimeError):
    """``reset_episode`` answered with a failure or a malformed response."""


class ArmStopped(RuntimeError):
    """``close()`` was called while waiting."""


def features_from_messages(gripper: PoseStamped, obj: PoseStamped, step: int, include_object_yaw: bool) -> np.ndarray:
    """The observation of the in-process env, composed from the arm's messages (same function)."""
    gp, go = pose_from_msg(gripper)
    op, oo = pose_from_msg(obj)
    return compose_features(gp, go, op, oo, step, contract.MAX_EPISODE_STEPS, include_object_yaw)


class RemoteArm:
    """The arm in ``node``'s namespace. ``discrete``: actions are indices of the task's discrete table."""

    def __init__(self, node: Node, *, height_hack: bool, discrete: bool, include_object_yaw: bool, timeout_s: float,
                 on_reject: Callable[[str, str, str], None]) -> None:
        self.node = node
        self.height_hack, self.discrete, self.include_object_yaw = height_hack, discrete, include_object_yaw
        self.feature_names = feature_names(include_object_yaw)
        self.timeout_s = float(timeout_s)
        self.on_reject = on_reject
        self.episode_started = False  # a reset succeeded and the episode has not ended
        self.object_id = -1
        self._inbox: dict[int, dict[str, Any]] = {}
        self._cond = threading.Condition()
        self._stop = threading.Event()
        self._last_cmd_ns = -1
        for kind, topic in ANSWER_KINDS.items():
            msg_type = DiagnosticArray if kind == "status" else PoseStamped
            node.create_subscription(msg_type, topic, lambda m, k=kind: self._on_answer(k, m), qos.STATE)
        node.create_subscription(JointState, contract.JOINT_STATES, self._on_joints, qos.STATE)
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
        status, obs = self._answer(stamp, deadline, "wait_obs")
        self.episode_started = True
        return obs, {"object_id": self.object_id, "step": status.step}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self.discrete:
            continuous = np.asarray(discrete_to_continuous(int(action), self.height_hack), dtype=np.float64)
        else:
            continuous = np.asarray(action, dtype=np.float32).reshape(-1)
        stamp = max(self.node.get_clock().now().nanoseconds, self._last_cmd_ns + 1)
        self._last_cmd_ns = stamp
        self._pub_cmd.publish(action_to_twist(continuous, self.height_hack, ns_to_stamp(stamp)))
        status, obs = self._answer(stamp, time.monotonic() + self.timeout_s, "wait_step")
        if status.done:
            self.episode_started = False
        info = {"object_id": self.object_id, "grasp_success": status.grasp_success, "step": status.step}
        return obs, float(status.reward), bool(status.done), False, info

    def connected(self) -> bool:
        """Reset service ready, ee_cmd matched and the answer topics published: nothing will be lost."""
        return (self._reset_client.service_is_ready() and self._pub_cmd.get_subscription_count() > 0
                and all(self.node.count_publishers(t) > 0 for t in ANSWER_KINDS.values()))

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

    def _parse_reset(self, response: Any) -> int:
        try:
            info = json.loads(response.message)
            if not response.success:
                raise ValueError(info.get("error", "reset failed"))
            stamp = int(info["stamp"]["sec"]) * 1_000_000_000 + int(info["stamp"]["nanosec"])
            self.object_id = int(info["object_id"])
        except Exception as error:  # malformed or failed reset
            self.on_reject(contract.RESET_EPISODE, "response", str(error))
            raise ArmResetFailed(f"reset_episode failed: {error}") from None
        return stamp

    def _answer(self, stamp: int, deadline: float, state: str) -> tuple[Any, np.ndarray]:
        """Waits for the three answers stamped ``stamp``; (episode status, features)."""
        with self._cond:
            while len(self._inbox.get(stamp, {})) < len(ANSWER_KINDS):
                remaining = deadline - time.monotonic()
                if self._stop.is_set():
                    raise ArmStopped(state)
                if remaining <= 0:
                    raise ArmTimeout(f"sim did not answer ({state}) within {self.timeout_s} s")
                self._cond.wait(min(remaining, 0.1))
            answer = self._inbox.pop(stamp)
        status = answer["status"]
        return status, features_from_messages(answer["gripper"], answer["object"], status.step,
                                              self.include_object_yaw)

    def _on_answer(self, kind: str, msg: Any) -> None:
        try:
            value = episode_status_from_msg(msg) if kind == "status" else msg
            if kind != "status":
                pose_from_msg(msg)
        except MessageRejected as error:
            self.on_reject(ANSWER_KINDS[kind], error.reason, str(error))
            return
        with self._cond:
            self._inbox.setdefault(stamp_to_ns(msg.header.stamp), {})[kind] = value
            while len(self._inbox) > INBOX_SIZE:
                del self._inbox[min(self._inbox)]
            self._cond.notify_all()

    def _on_joints(self, msg: JointState) -> None:
        try:
            joint_state_from_msg(msg)
        except MessageRejected as error:
            self.on_reject(contract.JOINT_STATES, error.reason, str(error))
