"""RemoteArm: the lock-step protocol as a Gymnasium-style env, against a scripted fake arm in-process.

The fake arm answers with decoys (other stamps, malformed messages) around every real answer, so the
tests show that only the answer matched by stamp is used, and that silence ends in ArmTimeout.
"""

import json
import time
from collections import Counter

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point32, PolygonStamped, PoseStamped, TwistStamped
from std_srvs.srv import Trigger

from kuka_rl.ros import contract, qos
from kuka_rl.ros.messages import footprint_to_msg, ns_to_stamp, pose_msg, stamp_to_ns, status_msg, twist_to_action
from kuka_rl.ros.remote_arm import ArmResetFailed, ArmTimeout, RemoteArm
from kuka_rl.task import compose_features, feature_names

DOWN = (0.0, 1.0, 0.0, 0.0)  # pi about y: the gripper pointing down with yaw pi, the start (driver rule R8)
RESET_NS = 5_000_000_000
#: The object's footprint: 0.12 x 0.05 m around (0.55, 0.02), long side along x.
FOOTPRINT = np.array([[0.49, -0.005], [0.61, -0.005], [0.61, 0.045], [0.49, 0.045]], dtype=np.float32)


class FakeArm:
    """Answers resets and commands on the contract's topics; ``silent`` stops it answering."""

    def __init__(self, node, *, fail_reset: bool = False, footprint: bool = False,
                 hostile_footprints: tuple = ()) -> None:
        self.node, self.fail_reset, self.silent = node, fail_reset, False
        self.step, self.commands = 0, []
        self.hostile_footprints = hostile_footprints  # stamp -> message, after the reset's real footprint
        self.gripper = node.create_publisher(PoseStamped, contract.GRIPPER_POSE, qos.STATE)
        self.object = node.create_publisher(PoseStamped, contract.OBJECT_POSE, qos.STATE)
        self.footprint = (node.create_publisher(PolygonStamped, contract.OBJECT_FOOTPRINT, qos.STATE)
                          if footprint else None)
        self.status = node.create_publisher(DiagnosticArray, contract.EPISODE_STATUS, qos.STATE)
        node.create_subscription(TwistStamped, contract.EE_CMD, self._on_command, qos.COMMAND)
        node.create_service(Trigger, contract.RESET_EPISODE, self._on_reset)

    def _answer(self, stamp_ns: int, x: float, done: bool = False, hostile: bool = False) -> None:
        stamp = ns_to_stamp(stamp_ns)
        self.gripper.publish(pose_msg((x, 0.0, 0.3), DOWN, stamp))
        self.object.publish(pose_msg((0.55, 0.02, 0.0), (0.0, 0.0, 0.0, 1.0), stamp))
        if self.footprint is not None:
            self.footprint.publish(footprint_to_msg(FOOTPRINT, stamp))
            for make in self.hostile_footprints if hostile else ():  # the awaited stamp: accepted, one would
                self.footprint.publish(make(stamp))  # replace the real footprint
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
        self._answer(RESET_NS, x=0.5, hostile=True)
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


def _arm(node, rejects, timeout_s=5.0, include_object_footprint=False):
    return RemoteArm(node, height_hack=True, discrete=False, include_object_yaw=False, timeout_s=timeout_s,
                     on_reject=lambda topic, reason, detail: rejects.append((topic, reason)),
                     include_object_footprint=include_object_footprint)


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


def _footprint(stamp, corners=FOOTPRINT, frame=contract.WORLD_FRAME) -> PolygonStamped:
    msg = footprint_to_msg(FOOTPRINT, stamp)
    msg.header.frame_id = frame
    msg.polygon.points = [Point32(x=float(x), y=float(y), z=0.0) for x, y in corners]
    return msg


#: Malformed footprints, each with the reason RemoteArm must count it under.
HOSTILE_FOOTPRINTS = {
    "frame": lambda stamp: _footprint(stamp, frame="camera"),
    "size": lambda stamp: _footprint(stamp, FOOTPRINT[:3]),
    "non_finite": lambda stamp: _footprint(stamp, np.where(np.eye(4, 2, dtype=bool), np.nan, FOOTPRINT)),
    "shape": lambda stamp: _footprint(stamp, FOOTPRINT[[0, 1, 3, 2]]),
    "range": lambda stamp: _footprint(stamp, FOOTPRINT * 100.0),
    "oversize": lambda stamp: _footprint(stamp, np.tile(FOOTPRINT, (100, 1))),  # 400 points: over 4096 bytes
}


def _wait_for(predicate, timeout_s=5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate() and time.monotonic() < deadline:
        time.sleep(0.01)
    return predicate()


def test_with_the_footprint_it_is_one_more_answer_and_malformed_ones_are_counted_not_used(graph):
    FakeArm(graph("fake_arm"), footprint=True, hostile_footprints=tuple(HOSTILE_FOOTPRINTS.values()))
    rejects = []
    arm = _arm(graph("actor"), rejects, include_object_footprint=True)
    assert arm.feature_names == feature_names(False, True)
    obs, _ = arm.reset()
    expected = compose_features((0.5, 0.0, 0.3), DOWN, (0.55, 0.02, 0.0), (0, 0, 0, 1), 0, contract.MAX_EPISODE_STEPS,
                                footprint=FOOTPRINT)
    np.testing.assert_array_equal(obs, expected)  # the real footprint, never a decoy
    assert obs.shape == (len(arm.feature_names),)
    obs, reward, terminated, *_ = arm.step(np.zeros(3, dtype=np.float32))
    obs, reward, terminated, *_ = arm.step(np.zeros(3, dtype=np.float32))  # the actor goes on: nothing stalled
    assert terminated and reward == 1.0
    want = Counter({(contract.GRIPPER_POSE, "frame"): 1})  # the reset's decoy pose
    want.update({(contract.OBJECT_FOOTPRINT, reason): 1 for reason in HOSTILE_FOOTPRINTS})
    assert _wait_for(lambda: Counter(rejects) == want), Counter(rejects)


def test_without_the_footprint_nothing_subscribes_to_it_and_with_it_a_driver_must_publish_it(graph):
    FakeArm(graph("fake_arm"))  # publishes no footprint
    node = graph("actor")
    plain = _arm(node, [])
    assert plain.feature_names == feature_names(False, False)
    assert node.count_subscribers(f"/arm0/{contract.OBJECT_FOOTPRINT}") == 0
    plain.reset()
    wants_it = _arm(graph("actor_fp"), [], timeout_s=1.0, include_object_footprint=True)
    assert node.count_subscribers(f"/arm0/{contract.OBJECT_FOOTPRINT}") == 1
    with pytest.raises(ArmTimeout, match="sim not available"):
        wants_it.reset()
