"""A stand-in arm driver for tests: a small kinematic model, *not* PyBullet, behind the sim_node contract.

It proves that anything speaking the documented contract (kuka_rl/ros/contract.py, docs/interfaces.md,
docs/real-robot.md) can replace sim_node under an unmodified actor_node. It is not a model of a real
iiwa and proves nothing about one.

The model (one command = one action period, ``contract.ACTION_PERIOD_S``):

- the end-effector position integrates ``ee_cmd``'s ``twist.linear`` (m/s, velocity-limited to
  ``contract.LINEAR_SPEED_PER_UNIT`` per axis) over the action period; x and y are clamped to the
  stock arm's workspace (``kuka_rl.envs.arm.X_LIMITS`` / ``Y_LIMITS``), z to [z_min, z_max];
  with ``height_hack`` the gripper goes down by ``DV`` per action whatever ``linear.z`` says;
- the wrist yaw integrates ``twist.angular.z`` (rad/s, limited to ``YAW_RATE_PER_UNIT``), a turn about the
  flange axis, which points down: a positive angular.z lowers the gripper yaw (driver rule R17);
- a fake object lies at a random position in the tray (the stock env's drop distribution);
- a "grasp" happens once the end effector is at z <= 0.1 m: it succeeds (reward 1) when the
  gripper is within ``grasp_tolerance_m`` of the object in x and y (the stand-in success detector);
  the episode ends at a grasp or after ``MAX_EPISODE_STEPS`` actions;
- ``joint_states`` carries plausible iiwa joint names and positions from a planar IK sketch.

Safety rules a real driver needs too: commands are clipped to the velocity limits, a command whose
stamp is not newer than the last accepted one (stale/duplicate), that arrives while no episode runs
or while the previous motion still executes, that is older than ``max_command_age_s`` or stamped more
than ``sim_node.future_tolerance_s`` ahead, is refused and counted; a malformed one (NaN, wrong frame)
is rejected and counted.

Run: ``python -m tests.ros.kinematic_arm_driver --ros-args -r __ns:=/arm0 -p config:=config/ddpg.yaml``.
No ``import pybullet`` here; note that ``kuka_rl.ros.contract`` takes its constants from
``kuka_rl.envs``, which imports pybullet as a library (no physics client is ever created here).
"""

from __future__ import annotations

import json
import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from kuka_rl.envs.arm import BASE_POSITION, X_LIMITS, Y_LIMITS
from kuka_rl.envs.kuka_grasp_env import BLOCK_RANDOM, GRASP_HEIGHT
from kuka_rl.envs.objects import resolve_object_ids
from kuka_rl.ros import contract, qos
from kuka_rl.ros.messages import (
    MessageRejected,
    check_stamp,
    joint_state_msg,
    ns_to_stamp,
    pose_msg,
    stamp_to_ns,
    status_msg,
    twist_to_action,
)
from kuka_rl.ros.node_main import run_node
from kuka_rl.ros.params import ParameterError, declare_config

NODE_NAME = "kinematic_arm_driver"
#: lbr_fri_ros2_stack's names (robot_name "lbr") and two gripper finger joints.
DEFAULT_JOINT_NAMES = ["lbr_A1", "lbr_A2", "lbr_A3", "lbr_A4", "lbr_A5", "lbr_A6", "lbr_A7",
                       "gripper_left_finger_joint", "gripper_right_finger_joint"]
HOME_POSITION = (0.537, 0.0, 0.476)  # where the stock arm's flange rests at home (m, world)
OBJECT_Z = -0.167  # an object resting on the tray (m)
FINGER_OPEN = 0.3  # rad
# iiwa 14 planar chain for the joint sketch: shoulder height above the base, upper arm, forearm, flange
SHOULDER_H, UPPER_ARM, FOREARM, FLANGE = 0.36, 0.42, 0.40, 0.126


def _quat_mul(a: tuple, b: tuple) -> tuple:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def _yaw_quat(yaw: float) -> tuple:
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


def gripper_orientation(wrist_yaw: float) -> tuple:
    """Pointing down (pi about y, as the stock gripper at home), turned by the wrist about the flange axis:
    the gripper yaw is pi - wrist_yaw, as in the simulator."""
    return _quat_mul((0.0, 1.0, 0.0, 0.0), _yaw_quat(wrist_yaw))


def joint_positions(ee: np.ndarray, wrist_yaw: float, finger: float) -> list[float]:
    """A plausible iiwa configuration for a flange pointing down at ``ee`` (planar IK sketch)."""
    bx, by, bz = BASE_POSITION
    a1 = math.atan2(ee[1] - by, ee[0] - bx)
    r = math.hypot(ee[0] - bx, ee[1] - by)
    h = ee[2] + FLANGE - (bz + SHOULDER_H)
    c = (r * r + h * h - UPPER_ARM ** 2 - FOREARM ** 2) / (2 * UPPER_ARM * FOREARM)
    elbow = math.acos(min(1.0, max(-1.0, c)))
    shoulder = math.atan2(r, h) - math.atan2(FOREARM * math.sin(elbow), UPPER_ARM + FOREARM * math.cos(elbow))
    a2, a4 = shoulder, -elbow
    a6 = math.pi - a2 + a4  # flange pointing down
    return [a1, a2, 0.0, a4, 0.0, a6, wrist_yaw, -finger, finger]


class KinematicArmDriver(Node):
    def _declare(self, name: str, default, description: str):
        """A read-only parameter typed by its default (rclpy's own typing)."""
        value = self.declare_parameter(name, default, ParameterDescriptor(description=description, read_only=True))
        return list(value.value) if isinstance(default, list) else value.value

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        # the same sim_node section of the run's params file as sim_node reads (height_hack, objects, ...)
        self.config = declare_config(self, "sim_node")
        s = self.config.sim
        self.height_hack = s.height_hack
        self.object_ids = resolve_object_ids(s.objects)
        seed = self._declare("seed", 0, "seed of the fake object placement")
        self.joint_names = self._declare("joint_names", DEFAULT_JOINT_NAMES, "names published in joint_states")
        self.grasp_tolerance = self._declare("grasp_tolerance_m", 0.03,
                                       "grasp succeeds within this x and y distance of the object (m)")
        self.z_min = self._declare("z_min", 0.05, "lowest end-effector height (m): workspace floor")
        self.z_max = self._declare("z_max", 0.6, "highest end-effector height (m)")
        self.motion_time_s = self._declare("motion_time_s", 0.0,
                                     "wall time one action takes before the answer (0: at once)")
        self.max_command_age_s = self._declare("max_command_age_s", 0.0,
                                         "refuse commands stamped longer ago than this (0: no check)")
        self.publish_clock = self._declare("publish_clock", False,
                                     "publish /clock (a real cell runs on wall time: off by default)")
        if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
            raise ParameterError(f"parameter 'seed' must be an integer >= 0, got {seed!r}")
        if not (isinstance(self.joint_names, list) and len(self.joint_names) == len(DEFAULT_JOINT_NAMES)
                and all(isinstance(n, str) and n for n in self.joint_names)):
            raise ParameterError(f"parameter 'joint_names' must list {len(DEFAULT_JOINT_NAMES)} names")
        for name in ("grasp_tolerance_m", "z_min", "z_max", "motion_time_s", "max_command_age_s"):
            value = self.get_parameter(name).value
            if isinstance(value, bool) or not isinstance(value, int | float) or value < 0:
                raise ParameterError(f"parameter {name!r} must be a number >= 0, got {value!r}")
        if not self.z_min <= GRASP_HEIGHT < self.z_max:
            raise ParameterError(f"need z_min <= {GRASP_HEIGHT} < z_max (the grasp height must be reachable)")
        self.rng = np.random.default_rng(seed)

        self.pub_joints = self.create_publisher(JointState, contract.JOINT_STATES, qos.STATE)
        self.pub_gripper = self.create_publisher(PoseStamped, contract.GRIPPER_POSE, qos.STATE)
        self.pub_object = self.create_publisher(PoseStamped, contract.OBJECT_POSE, qos.STATE)
        self.pub_status = self.create_publisher(DiagnosticArray, contract.EPISODE_STATUS, qos.STATE)
        self.pub_clock = self.create_publisher(Clock, contract.CLOCK, qos.CLOCK) if self.publish_clock else None
        self.create_subscription(TwistStamped, contract.EE_CMD, self._on_command, qos.COMMAND)
        self.create_service(Trigger, contract.RESET_EPISODE, self._on_reset)

        self.ee = np.array(HOME_POSITION)
        self.wrist_yaw = 0.0
        self.finger = FINGER_OPEN
        self.object_position = np.zeros(3)
        self.object_yaw = 0.0
        self.episode = 0
        self.active = False
        self.busy = None  # timer of the motion in progress
        self.actions = 0
        self.last_cmd_ns = -1
        self.last_answer_ns = -1
        self.counters = {"commands_accepted": 0, "commands_refused": 0, "commands_malformed": 0, "resets": 0}
        self.last = {"step": 0, "reward": 0.0, "done": False, "grasp_success": False, "object_id": -1}
        self.get_logger().info(f"ready: kinematic stand-in driver, height_hack={self.height_hack} "
                               f"objects={s.objects} grasp_tolerance_m={self.grasp_tolerance}")

    # ------------------------------------------------------------------------------------ handlers

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self.busy is not None:  # a motion still executes: finish it first
            self._cancel_motion()
        u = self.rng.random(3)
        self.object_position = np.array([0.4 + BLOCK_RANDOM * u[0], BLOCK_RANDOM * (u[1] - 0.5), OBJECT_Z])
        self.object_yaw = math.pi / 2 + BLOCK_RANDOM * math.pi * u[2]
        object_id = int(self.object_ids[int(self.rng.integers(len(self.object_ids)))])
        self.ee, self.wrist_yaw, self.finger = np.array(HOME_POSITION), 0.0, FINGER_OPEN
        self.episode += 1
        self.active = True
        self.counters["resets"] += 1
        self.last = {"step": 0, "reward": 0.0, "done": False, "grasp_success": False, "object_id": object_id}
        stamp_ns = max(self.get_clock().now().nanoseconds, self.last_answer_ns + 1)
        response.success = True
        response.message = json.dumps({"object_id": object_id, "episode": self.episode, "stamp": {
            "sec": stamp_ns // 1_000_000_000, "nanosec": stamp_ns % 1_000_000_000}})
        self._publish(stamp_ns, self.ee, self.wrist_yaw)
        return response

    def _refuse(self, why: str) -> None:
        self.counters["commands_refused"] += 1
        self.get_logger().warning(f"ee_cmd refused: {why}; {self.counters['commands_refused']} so far",
                                  throttle_duration_sec=2.0)

    def _on_command(self, msg: TwistStamped) -> None:
        try:  # validates the frame and finiteness; the velocity limit is the clip to [-1, 1] units
            action = twist_to_action(msg, self.height_hack)
        except MessageRejected as error:
            self.counters["commands_malformed"] += 1
            self.get_logger().warning(f"malformed ee_cmd rejected ({error})", throttle_duration_sec=2.0)
            return
        stamp_ns = stamp_to_ns(msg.header.stamp)
        try:  # a forged future stamp would make every honest command after it stale
            check_stamp(stamp_ns, self.get_clock().now().nanoseconds, self.config.sim.future_tolerance_s, "ee_cmd")
        except MessageRejected as error:
            return self._refuse(str(error))
        age_s = (self.get_clock().now().nanoseconds - stamp_ns) / 1e9
        if not self.active:
            return self._refuse("no episode running (call reset_episode)")
        if stamp_ns <= self.last_cmd_ns:
            return self._refuse("stale or duplicate stamp")
        if self.busy is not None:
            return self._refuse("previous motion still executing")
        if self.max_command_age_s and age_s > self.max_command_age_s:
            return self._refuse(f"command is {age_s:.3f} s old (max_command_age_s {self.max_command_age_s})")
        self.last_cmd_ns = stamp_ns
        self.counters["commands_accepted"] += 1
        period = contract.ACTION_PERIOD_S
        velocity = action[:2] * contract.LINEAR_SPEED_PER_UNIT
        vz = -contract.LINEAR_SPEED_PER_UNIT if self.height_hack else action[2] * contract.LINEAR_SPEED_PER_UNIT
        ee = self.ee + np.array([velocity[0], velocity[1], vz]) * period
        ee[0] = min(max(ee[0], X_LIMITS[0]), X_LIMITS[1])
        ee[1] = min(max(ee[1], Y_LIMITS[0]), Y_LIMITS[1])
        ee[2] = min(max(ee[2], self.z_min), self.z_max)
        self.ee = ee
        self.wrist_yaw += float(action[-1]) * contract.YAW_RATE_PER_UNIT * period
        self.actions += 1
        step = self.last["step"] + 1
        # the observation is taken where the grasp is decided, before the scripted close and lift
        observed_ee, observed_yaw, object_position = ee.copy(), self.wrist_yaw, self.object_position.copy()
        success, grasped = False, bool(ee[2] <= GRASP_HEIGHT)
        if grasped:  # the scripted grasp of the driver side; the success detector is the x/y distance
            success = bool(np.all(np.abs(self.object_position[:2] - ee[:2]) <= self.grasp_tolerance))
            self.finger = 0.0
            if success:
                self.object_position = self.object_position + np.array([0.0, 0.0, 0.3])  # lifted
        done = grasped or step >= contract.MAX_EPISODE_STEPS
        self.active = not done
        self.last = {"step": step, "reward": 1.0 if success else 0.0, "done": done, "grasp_success": success,
                     "object_id": self.last["object_id"]}
        if self.motion_time_s > 0:  # answer once the motion has taken its time
            def answer() -> None:
                self._cancel_motion()
                self._publish(stamp_ns, observed_ee, observed_yaw, object_position)
            self.busy = self.create_timer(float(self.motion_time_s), answer)
        else:
            self._publish(stamp_ns, observed_ee, observed_yaw, object_position)

    def _cancel_motion(self) -> None:
        if self.busy is not None:
            self.busy.cancel()
            self.destroy_timer(self.busy)
            self.busy = None

    # ---------------------------------------------------------------------------------- publishing

    def _publish(self, stamp_ns: int, ee: np.ndarray, wrist_yaw: float, object_position=None) -> None:
        self.last_answer_ns = stamp_ns
        stamp = ns_to_stamp(stamp_ns)
        obj = self.object_position if object_position is None else object_position
        self.pub_joints.publish(joint_state_msg(self.joint_names, joint_positions(ee, wrist_yaw, self.finger), stamp))
        self.pub_gripper.publish(pose_msg(ee, gripper_orientation(wrist_yaw), stamp))
        self.pub_object.publish(pose_msg(obj, _yaw_quat(self.object_yaw), stamp))
        values = {"episode": self.episode, **self.last, **self.counters}
        assert tuple(values) == contract.EPISODE_STATUS_KEYS, "episode_status keys drifted from the contract"
        self.pub_status.publish(status_msg(contract.EPISODE_STATUS_NAME, values, stamp,
                                           hardware_id=self.get_namespace()))
        if self.pub_clock is not None:
            self.pub_clock.publish(Clock(clock=ns_to_stamp(int(self.actions * contract.ACTION_PERIOD_S * 1e9))))


def main(args: list[str] | None = None) -> int:
    return run_node(KinematicArmDriver, NODE_NAME, args)


if __name__ == "__main__":
    raise SystemExit(main())
