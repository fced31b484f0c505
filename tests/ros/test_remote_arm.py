"""RemoteArm: the lock-step protocol as a Gymnasium-style env, against a scripted fake arm in-process.

The fake arm answers with decoys (other stamps, malformed messages) around every real answer, so the
tests show that only the answer matched by stamp is used, and that silence ends in ArmTimeout.
"""

import json

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from std_srvs.srv import Trigger

from kuka_rl.ros import contract, qos
from kuka_rl.ros.messages import ns_to_stamp, pose_msg, stamp_to_ns, status_msg, twist_to_action
from kuka_rl.ros.remote_arm import ArmResetFailed, ArmTimeout, RemoteArm
from kuka_rl.task import compose_features

DOWN = (0.0, 1.0, 0.0, 0.0)  # pi about y: the gripper pointing down with yaw pi, the start (driver rule R8)
RESET_NS = 5_000_000_000


class FakeArm:
    """Answers resets and commands on the contract's topics; ``silent`` stops it answering."""

    def __init__(self, node, *, fail_reset: bool = False) -> None:
        self.node, self.fail_reset, self.silent = node, fail_reset, False
        self.step, self.commands = 0, []
        self.gripper = node.create_publisher(PoseStamped, contract.GRIPPER_POSE, qos.STATE)
        self.object = node.create_publisher(PoseStamped, contract.OBJECT_POSE, qos.STATE)
        self.status = node.create_publisher(DiagnosticArray, contract.EPISODE_STATUS, qos.STATE)
        node.create_subscription(TwistStamped, contract.EE_CMD, self._on_command, qos.COMMAND)
        node.create_service(Trigger, contract.RESET_EPISODE, self._on_reset)

    def _answer(self, stamp_ns: int, x: float, done: bool = False) -> None:
        stamp = ns_to_stamp(stamp_ns)
        self.gripper.publish(pose_msg((x, 0.0, 0.3), DOWN, stamp))
        self.object.publish(pose_msg((0.55, 0.02, 0.0), (0.0, 0.0, 0.0, 1.0), stamp))
        self.status.publish(status_msg(contract.EPISODE_STATUS_NAME, {
            "episode": 1, "step": self.step, "reward": float(done), "done": done, "grasp_success": done,
            "object_id": 3}, stamp))

    def _on_reset(self, request, response):
        self.step = 0
        if self.fail_reset:
            response.success, response.message = False, json.dumps({"error": "arm in fault"})
            return response
        self._answer(RESET_NS - 1, x=9.0)  # a decoy with another stamp, published first
        broken = pose_msg((0.5, 0.0, 0.3), DOWN, ns_to_stamp(RESET_NS))
        broken.header.frame_id = "camera"  # malformed: refused, counted, not used
        self.gripper.publish(broken)
        self._answer(RESET_NS, x=0.5)
        response.success = True
        response.message = json.dumps({"object_id": 3, "episode": 1, "stamp": {"sec": 5, "nanosec": 0}})
        return response

    def _on_command(self, msg: TwistStamped) -> None:
        if self.silent:
            return
        self.commands.append((stamp_to_ns(msg.header.stamp), twist_to_action(msg, True)))
        self.step += 1
        self._answer(stamp_to_ns(msg.header.stamp) + 1, x=8.0)  # an answer to no command
        self._answer(stamp_to_ns(msg.header.stamp), x=0.5 + 0.01 * self.step, done=self.step == 2)


@pytest.fixture
def graph(in_process_graph):
    return in_process_graph


def _arm(node, rejects, timeout_s=5.0):
    return RemoteArm(node, height_hack=True, discrete=False, include_object_yaw=False, timeout_s=timeout_s,
                     on_reject=lambda topic, reason, detail: rejects.append((topic, reason)))


def test_reset_and_step_use_only_the_answer_matched_by_stamp(graph):
    fake = FakeArm(graph("fake_arm"))
    rejects = []
    arm = _arm(graph("actor"), rejects)
    obs, info = arm.reset()
    expected = compose_features((0.5, 0.0, 0.3), DOWN, (0.55, 0.02, 0.0), (0, 0, 0, 1), 0, contract.MAX_EPISODE_STEPS)
    np.testing.assert_array_equal(obs, expected)
    assert info["object_id"] == 3 and arm.episode_started
    assert rejects == [(contract.GRIPPER_POSE, "frame")]

    obs, reward, terminated, truncated, info = arm.step(np.array([0.5, -0.25, 0.0], dtype=np.float32))
    assert obs[0] == pytest.approx(0.51) and reward == 0.0 and not terminated and not truncated
    obs, reward, terminated, _, info = arm.step(np.array([0.0, 0.0, 0.0], dtype=np.float32))
    assert obs[0] == pytest.approx(0.52) and reward == 1.0 and terminated and info["grasp_success"]
    assert not arm.episode_started
    (first, action), (second, _) = fake.commands
    assert second > first  # fresh, strictly increasing stamps
    np.testing.assert_allclose(action, [0.5, -0.25, 0.0])  # (dx, dy, da) round trip through the twist


def test_a_silent_arm_times_out_and_a_failed_reset_is_reported(graph):
    fake = FakeArm(graph("fake_arm"))
    arm = _arm(graph("actor"), [], timeout_s=1.0)
    arm.reset()
    fake.silent = True
    with pytest.raises(ArmTimeout, match="wait_step"):
        arm.step(np.zeros(3, dtype=np.float32))

    FakeArm(graph("broken_arm", namespace="/arm1"), fail_reset=True)
    rejects = []
    broken = _arm(graph("actor1", namespace="/arm1"), rejects, timeout_s=3.0)
    with pytest.raises(ArmResetFailed, match="arm in fault"):
        broken.reset()
    assert rejects == [(contract.RESET_EPISODE, "response")]

    nobody = _arm(graph("actor2", namespace="/arm2"), [], timeout_s=0.5)
    with pytest.raises(ArmTimeout, match="sim not available"):
        nobody.reset()
