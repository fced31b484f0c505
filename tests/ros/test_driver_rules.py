"""The driver contract's rules (kuka_rl/ros/driver_rules.py): the numbers come from the simulator, the checks
tell the documented readings apart, the docs carry the rules table, and the actor's monitor rejects a
broken MUST by name and warns once about a SHOULD."""

import math
from pathlib import Path

import numpy as np
import pytest

from kuka_rl.ros import contract
from kuka_rl.ros import driver_rules as rules
from kuka_rl.ros.messages import EpisodeStatus
from kuka_rl.task import yaw_from_quaternion

REPO = Path(__file__).resolve().parents[2]
PI_ABOUT_X = (1.0, 0.0, 0.0, 0.0)
PI_ABOUT_Y = (0.0, 1.0, 0.0, 0.0)


def status(step=0, reward=0.0, done=False, success=False, episode=1, object_id=3):
    return EpisodeStatus(episode, step, reward, done, success, object_id)


def test_the_start_pose_is_the_simulated_one():
    from kuka_rl.envs import KukaGraspEnv

    env = KukaGraspEnv()
    try:
        for seed in (0, 7):
            env.reset(seed=seed)
            position, orientation, _, _ = env.observed_poses
            assert math.dist(position, rules.START_POSITION) < 1e-3
            assert np.allclose(orientation, rules.START_ORIENTATION, atol=1e-3)
            assert rules.check_start_yaw(yaw_from_quaternion(orientation)) is None
            assert rules.check_start_position(position) is None and rules.check_pointing_down(orientation) is None
            env.step(np.array([0.0, 0.0, 1.0], dtype=np.float32))  # +1 yaw unit: the sim's sign
            _, turned, _, _ = env.observed_poses
            assert rules.check_yaw_sign(yaw_from_quaternion(orientation), yaw_from_quaternion(turned), 1.0) is None
            assert math.remainder(yaw_from_quaternion(turned) - yaw_from_quaternion(orientation), 2 * math.pi) < -0.2
    finally:
        env.close()


def test_pointing_down_about_x_or_y_differ_by_pi_in_yaw():
    # both point down (R10), only pi about y has the start yaw (R8)
    assert rules.tilt_deg(PI_ABOUT_X) == pytest.approx(0.0) and rules.tilt_deg(PI_ABOUT_Y) == pytest.approx(0.0)
    assert yaw_from_quaternion(PI_ABOUT_Y) == pytest.approx(math.pi)
    assert yaw_from_quaternion(PI_ABOUT_X) == pytest.approx(0.0)
    assert rules.check_start_yaw(yaw_from_quaternion(PI_ABOUT_Y)) is None
    assert "pi about y" in rules.check_start_yaw(yaw_from_quaternion(PI_ABOUT_X))
    assert rules.check_start_yaw(-math.pi + 0.3) is None  # -pi is pi: the check wraps
    tilted = (math.sin(math.radians(140) / 2), 0.0, 0.0, math.cos(math.radians(140) / 2))  # 40 deg off down
    assert "40.0 deg" in rules.check_pointing_down(tilted)
    assert rules.check_pointing_down((0.0, 0.0, 0.0, 1.0)) is not None  # pointing up


def test_the_yaw_sign_check_tells_the_conventions_apart():
    assert rules.check_yaw_sign(math.pi, math.pi - 0.25, 1.0) is None  # the sim: +angular.z lowers the yaw
    assert "lowers the yaw" in rules.check_yaw_sign(math.pi, -math.pi + 0.25, 1.0)  # world +z, across the wrap
    assert rules.check_yaw_sign(0.0, 0.02, 0.2) is None  # a turn under 0.1 rad is not judged
    assert rules.check_yaw_sign(0.0, 0.0, 1.0) is None  # not turning (a joint limit) is not the wrong way


def test_status_checks():
    assert rules.check_reset_status(status()) is None
    assert "step 1" in rules.check_reset_status(status(step=1))
    assert rules.check_step(2, status(step=3)) is None and "step 4" in rules.check_step(2, status(step=4))
    assert "not done" in rules.check_step(7, status(step=8))
    assert rules.check_reward(status(step=5, reward=1.0, done=True, success=True)) is None
    assert rules.check_reward(status(step=5, reward=0.5)) is not None
    assert rules.check_reward(status(step=3, reward=1.0, success=True)) is not None  # before done
    assert rules.check_reward(status(step=5, reward=0.0, done=True, success=True)) is not None
    assert rules.check_object_id(10, (1, 2, 3)) is not None and rules.check_object_id(2, (1, 2, 3)) is None
    assert "differs" in rules.check_object_id(2, (1, 2, 3), expected=3)
    assert rules.check_status_text({"done": "True", "grasp_success": "false"}) is not None
    assert rules.check_reset_stamp_later(5, 5) is not None and rules.check_reset_stamp_later(6, 5) is None
    assert rules.check_reset_stamp_ahead(3_000_000_000, 0) is not None and rules.check_reset_stamp_clock(0, 1) is None
    assert rules.check_episode_number(2, 2, previous_episode=1) is None and rules.check_episode_number(0, 0) is not None


def test_the_docs_carry_the_rules_table():
    text = (REPO / "docs" / "real-robot.md").read_text()
    assert rules.markdown_table() in text, "regenerate: from kuka_rl.ros.driver_rules import markdown_table"
    assert [r.id for r in rules.RULES] == [f"R{i}" for i in range(1, len(rules.RULES) + 1)]


def test_the_monitor_rejects_a_must_by_name_and_warns_once_per_should():
    rejects, warnings = [], []
    monitor = rules.DriverMonitor("/arm0", lambda t, r, d: rejects.append((t, r)), warnings.append,
                                  object_ids=(1, 2, 3))
    monitor.check_reset_response({"object_id": 3, "episode": 1}, stamp_ns=10, last_used_ns=-1)
    features = [*rules.START_POSITION, yaw_from_quaternion(PI_ABOUT_X), 0.0, 0.0, 0.0, 1.0]
    with pytest.raises(rules.DriverRuleViolation, match=r"R8 \(MUST, start yaw\)"):
        monitor.check_reset(status(), features)
    assert rejects == [(contract.GRIPPER_POSE, "R8")]

    with pytest.raises(rules.DriverRuleViolation, match="R5"):  # a stamp already used
        monitor.check_reset_response({"object_id": 3, "episode": 2}, stamp_ns=10, last_used_ns=12)
    with pytest.raises(rules.DriverRuleViolation, match="R3"):
        monitor.check_reset_response({"object_id": 10, "episode": 2}, stamp_ns=20, last_used_ns=12)
    assert rejects[1:] == [(contract.RESET_EPISODE, "R5"), (contract.RESET_EPISODE, "R3")]

    monitor.check_joints(["a", "b"])
    monitor.check_joints(["a", "b"])
    assert monitor.warnings == {"R27": 2} and len(warnings) == 1 and "R27 (SHOULD, joint_states)" in warnings[0]


# ----------------------------------------------------------------------- RemoteArm (the actor) enforces

class WrongArm:
    """A driver that points down as ``start`` and turns the wrist about world +z (the wrong way)."""

    def __init__(self, node, start) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped, TwistStamped
        from std_srvs.srv import Trigger

        from kuka_rl.ros import qos

        self.node, self.start, self.yaw, self.step = node, start, 0.0, 0
        self.gripper = node.create_publisher(PoseStamped, contract.GRIPPER_POSE, qos.STATE)
        self.object = node.create_publisher(PoseStamped, contract.OBJECT_POSE, qos.STATE)
        self.status = node.create_publisher(DiagnosticArray, contract.EPISODE_STATUS, qos.STATE)
        node.create_subscription(TwistStamped, contract.EE_CMD, self._on_command, qos.COMMAND)
        node.create_service(Trigger, contract.RESET_EPISODE, self._on_reset)

    def _answer(self, stamp_ns: int) -> None:
        from kuka_rl.ros.messages import ns_to_stamp, pose_msg, status_msg

        stamp = ns_to_stamp(stamp_ns)
        turn = (0.0, 0.0, math.sin(self.yaw / 2), math.cos(self.yaw / 2))
        self.gripper.publish(pose_msg(rules.START_POSITION, _quat_mul(turn, self.start), stamp))
        self.object.publish(pose_msg((0.55, 0.02, -0.17), (0.0, 0.0, 0.0, 1.0), stamp))
        self.status.publish(status_msg(contract.EPISODE_STATUS_NAME, {
            "episode": 1, "step": self.step, "reward": 0.0, "done": False, "grasp_success": False,
            "object_id": 3}, stamp, hardware_id="/arm0"))

    def _on_reset(self, request, response):
        import json

        self.yaw, self.step = 0.0, 0
        stamp = self.node.get_clock().now().nanoseconds
        self._answer(stamp)
        response.success = True
        response.message = json.dumps({"object_id": 3, "episode": 1, "stamp": {
            "sec": stamp // 1_000_000_000, "nanosec": stamp % 1_000_000_000}})
        return response

    def _on_command(self, msg) -> None:
        from kuka_rl.ros.messages import stamp_to_ns, twist_to_action

        self.yaw += float(twist_to_action(msg, True)[-1]) * 0.25
        self.step += 1
        self._answer(stamp_to_ns(msg.header.stamp))


def _quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


@pytest.fixture
def arms(in_process_graph):
    """(RemoteArm, rejects) against a wrong driver starting at ``start``, in one in-process graph."""
    from kuka_rl.ros.remote_arm import RemoteArm

    def make(start):
        driver, actor = in_process_graph("wrong_arm"), in_process_graph("actor")
        rejects = []
        WrongArm(driver, start)
        arm = RemoteArm(actor, height_hack=True, discrete=False, include_object_yaw=False, timeout_s=10.0,
                        on_reject=lambda topic, reason, detail: rejects.append((topic, reason)), object_ids=(1, 2, 3))
        return arm, rejects

    return make


def test_the_actor_rejects_the_pi_about_x_start(arms):
    arm, rejects = arms(PI_ABOUT_X)
    with pytest.raises(rules.DriverRuleViolation, match=r"R8 \(MUST, start yaw\).*yaw 0\.000 rad"):
        arm.reset()
    assert rejects == [(contract.GRIPPER_POSE, "R8")] and not arm.episode_started


def test_the_actor_rejects_a_yaw_turned_about_world_z(arms):
    arm, rejects = arms(PI_ABOUT_Y)
    arm.reset()
    arm.step(np.array([0.5, 0.0, 0.0], dtype=np.float32))  # no turn: nothing to judge
    with pytest.raises(rules.DriverRuleViolation, match=r"R17 \(MUST, yaw sign\)"):
        arm.step(np.array([0.0, 0.0, 1.0], dtype=np.float32))
    assert rejects == [(contract.GRIPPER_POSE, "R17")]
