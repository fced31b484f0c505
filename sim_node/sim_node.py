"""sim_node: the PyBullet grasping world (``kuka_rl.envs.KukaGraspEnv``) behind arm-level topics.

Contract (kuka_rl/ros/contract.py, docs/interfaces.md), all names relative to the node's namespace:

- publishes ``joint_states`` (sensor_msgs/JointState), ``gripper_pose`` and ``object_pose``
  (geometry_msgs/PoseStamped, frame ``world``), ``episode_status`` (diagnostic_msgs/DiagnosticArray)
  and ``/clock`` (rosgraph_msgs/Clock, sim time), once per answered command or reset, every one
  stamped with the stamp of what it answers; with ``include_object_footprint`` also ``object_footprint``
  (geometry_msgs/PolygonStamped: the env's ``observed_footprint`` corners at z = its ``observed_top_z``) and
  with ``include_object_silhouette`` ``object_silhouette`` (the env's ``observed_silhouette`` hull), with
  ``include_object_heightmap`` ``object_cloud`` (sensor_msgs/PointCloud2: the env's ``observed_cloud`` points);
- subscribes ``ee_cmd`` (geometry_msgs/TwistStamped): one env step per accepted command; a command
  whose stamp is not newer than the last accepted one or the episode's reset stamp (stale or
  duplicate), or that arrives while no episode runs, is refused; one stamped more than
  ``future_tolerance_s`` ahead of this node's clock is refused too (it would make every honest
  command after it stale); a malformed one (NaN, wrong frame, over
  ``contract.MAX_BYTES``) is rejected; all are counted in ``episode_status`` and logged (throttled,
  sender strings clipped);
- serves ``reset_episode`` (std_srvs/Trigger): starts an episode; ``response.message`` is JSON
  ``{"object_id", "episode", "stamp": {"sec", "nanosec"}}`` naming the stamp of the observation it
  publishes right after.

The env always runs with continuous actions (a discrete actor sends the equivalent continuous
vector, ``kuka_rl.task.discrete_to_continuous``). Parameters: the ``sim_node`` section of the
run config (``height_hack``, ``objects``, ``num_objects``, ``include_object_yaw``,
``include_object_footprint``, ``include_object_silhouette``, ``include_object_height``,
``include_object_heightmap``, ``physics``,
``future_tolerance_s``; ``action_type`` is accepted for the shared file but the env is continuous), plus
``seed`` (episode seeds, as the in-process trainer derives them), ``joint_names`` (names published in
``joint_states``) and ``publish_clock`` (``/clock`` is global: with several sims in one graph, let one publish it).
"""

from __future__ import annotations

import json

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PolygonStamped, PoseStamped, TwistStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState, PointCloud2
from std_srvs.srv import Trigger

from kuka_rl.envs import KukaGraspEnv
from kuka_rl.envs.kuka_grasp_env import ACTION_REPEAT, MAX_STEPS
from kuka_rl.ros import contract, qos
from kuka_rl.ros.messages import (
    MessageRejected,
    bounded_subscription,
    check_stamp,
    cloud_to_msg,
    footprint_to_msg,
    joint_state_msg,
    ns_to_stamp,
    pose_msg,
    silhouette_to_msg,
    stamp_to_ns,
    status_msg,
    twist_to_action,
)
from kuka_rl.ros.node_main import run_node
from kuka_rl.ros.params import ParameterError, declare_node
from kuka_rl.training.common import episode_seed

PHYSICS_STEPS_PER_S = 240  # sim time = physics steps / 240 s


class SimNode(Node):
    def __init__(self) -> None:
        super().__init__("sim_node")
        self.config, own = declare_node(self, "sim_node")
        s = self.config.sim
        self.seed = own.seed
        # The env computes dv * action in the action's dtype (as the stock env): feed it what the in-process
        # trainer feeds it, float32 for a continuous agent, float64 for a discrete config (the exact
        # equivalent of the discrete table's moves).
        self.action_dtype = np.float64 if s.action_type == "discrete" else np.float32
        self.env = KukaGraspEnv(height_hack=s.height_hack, action_type="continuous", objects=s.objects,
                                num_objects=s.num_objects, include_object_yaw=s.include_object_yaw, physics=s.physics,
                                include_object_footprint=s.include_object_footprint,
                                include_object_silhouette=s.include_object_silhouette,
                                include_object_height=s.include_object_height,
                                include_object_heightmap=s.include_object_heightmap)
        default_names = list(self.env.arm.joint_names)
        names = own.joint_names or default_names
        if len(names) != len(default_names):
            self.env.close()
            raise ParameterError(f"parameter 'joint_names' must list {len(default_names)} names (iiwa + gripper), "
                                 f"got {len(names)}")
        self.joint_names = names
        self.publish_clock = own.publish_clock
        self.future_tolerance_s = s.future_tolerance_s

        self.pub_joints = self.create_publisher(JointState, contract.JOINT_STATES, qos.STATE)
        self.pub_gripper = self.create_publisher(PoseStamped, contract.GRIPPER_POSE, qos.STATE)
        self.pub_object = self.create_publisher(PoseStamped, contract.OBJECT_POSE, qos.STATE)
        self.pub_status = self.create_publisher(DiagnosticArray, contract.EPISODE_STATUS, qos.STATE)
        self.pub_footprint = (self.create_publisher(PolygonStamped, contract.OBJECT_FOOTPRINT, qos.STATE)
                              if s.include_object_footprint else None)
        self.pub_silhouette = (self.create_publisher(PolygonStamped, contract.OBJECT_SILHOUETTE, qos.STATE)
                               if s.include_object_silhouette else None)
        self.pub_cloud = (self.create_publisher(PointCloud2, contract.OBJECT_CLOUD, qos.STATE)
                          if s.include_object_heightmap else None)
        self.pub_clock = self.create_publisher(Clock, contract.CLOCK, qos.CLOCK)
        bounded_subscription(self, TwistStamped, contract.EE_CMD, self._on_command, qos.COMMAND,
                             contract.MAX_BYTES[contract.EE_CMD], self._malformed)
        self.create_service(Trigger, contract.RESET_EPISODE, self._on_reset)

        self.episode = 0  # episodes started
        self.active = False  # an episode runs and is not done
        self.physics_steps = 0  # nominal physics steps since start (sim time)
        self.last_cmd_ns = -1
        self.last_answer_ns = -1
        self.counters = {"commands_accepted": 0, "commands_refused": 0, "commands_malformed": 0, "resets": 0}
        self.last = {"step": 0, "reward": 0.0, "done": False, "grasp_success": False, "object_id": -1}
        self.get_logger().info(
            f"ready: objects={s.objects} num_objects={s.num_objects} height_hack={s.height_hack} "
            f"include_object_yaw={s.include_object_yaw} include_object_footprint={s.include_object_footprint} "
            f"include_object_silhouette={s.include_object_silhouette} include_object_height={s.include_object_height} "
            f"include_object_heightmap={s.include_object_heightmap} seed={self.seed}")

    # ---------------------------------------------------------------------------------- handlers

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        try:
            _, info = self.env.reset(seed=episode_seed(self.seed, self.episode))
        except Exception as error:  # a broken world must not take the node down
            self.get_logger().error(f"reset failed: {error}")
            response.success, response.message = False, json.dumps({"error": str(error)})
            return response
        self.episode += 1
        self.active = True
        self.physics_steps += 1 + self.env.physics.settle_steps * self.env.num_objects  # nominal: the profile's
        self.counters["resets"] += 1
        self.last = {"step": 0, "reward": 0.0, "done": False, "grasp_success": False,
                     "object_id": int(info["object_id"])}
        stamp_ns = max(self.get_clock().now().nanoseconds, self.last_answer_ns + 1)
        self.last_cmd_ns = max(self.last_cmd_ns, stamp_ns)  # a command must be newer than its episode's reset
        response.success = True
        stamp = {"sec": stamp_ns // 1_000_000_000, "nanosec": stamp_ns % 1_000_000_000}
        response.message = json.dumps({"object_id": int(info["object_id"]), "episode": self.episode, "stamp": stamp})
        self._publish(stamp_ns)
        return response

    def _malformed(self, error: MessageRejected) -> None:
        self.counters["commands_malformed"] += 1
        self.get_logger().warning(f"malformed ee_cmd rejected ({error}); "
                                  f"{self.counters['commands_malformed']} so far", throttle_duration_sec=2.0)

    def _on_command(self, msg: TwistStamped) -> None:
        try:
            action = twist_to_action(msg, self.env.height_hack).astype(self.action_dtype)
        except MessageRejected as error:
            self._malformed(error)
            return
        stamp_ns = stamp_to_ns(msg.header.stamp)
        try:
            check_stamp(stamp_ns, self.get_clock().now().nanoseconds, self.future_tolerance_s, "ee_cmd")
        except MessageRejected as error:
            self.counters["commands_refused"] += 1
            self.get_logger().warning(f"ee_cmd refused ({error}); {self.counters['commands_refused']} refused so far",
                                      throttle_duration_sec=2.0)
            return
        if stamp_ns <= self.last_cmd_ns or not self.active:
            self.counters["commands_refused"] += 1
            why = "stale or duplicate stamp" if self.active else "no episode running (call reset_episode)"
            self.get_logger().warning(f"ee_cmd refused: {why}; {self.counters['commands_refused']} so far",
                                      throttle_duration_sec=2.0)
            return
        self.last_cmd_ns = stamp_ns
        step_before = self.last["step"]
        _, reward, terminated, truncated, info = self.env.step(action)
        self.counters["commands_accepted"] += 1
        # nominal physics steps: the last allowed action runs one (stock quirk), a grasp 1000
        self.physics_steps += 1 if step_before + 1 >= MAX_STEPS else ACTION_REPEAT
        if info["grasp_attempted"] and terminated:
            self.physics_steps += self.env.physics.grasp_close_steps + self.env.physics.grasp_lift_steps
        done = bool(terminated or truncated)
        self.active = not done
        self.last = {"step": int(info["step"]), "reward": float(reward), "done": done,
                     "grasp_success": bool(info["grasp_success"]), "object_id": int(info["object_id"])}
        self._publish(stamp_ns)

    # ---------------------------------------------------------------------------------- publishing

    def _publish(self, stamp_ns: int) -> None:
        self.last_answer_ns = stamp_ns
        stamp = ns_to_stamp(stamp_ns)
        ee_position, gripper_orientation, object_position, object_orientation = self.env.observed_poses
        self.pub_joints.publish(joint_state_msg(self.joint_names, self.env.arm.joint_positions(), stamp))
        self.pub_gripper.publish(pose_msg(ee_position, gripper_orientation, stamp))
        self.pub_object.publish(pose_msg(object_position, object_orientation, stamp))
        if self.pub_footprint is not None:
            self.pub_footprint.publish(footprint_to_msg(self.env.observed_footprint, stamp, self.env.observed_top_z))
        if self.pub_silhouette is not None:
            self.pub_silhouette.publish(silhouette_to_msg(self.env.observed_silhouette, stamp))
        if self.pub_cloud is not None:
            self.pub_cloud.publish(cloud_to_msg(self.env.observed_cloud, stamp))
        values = {"episode": self.episode, **self.last, **self.counters}
        self.pub_status.publish(status_msg(contract.EPISODE_STATUS_NAME, values, stamp,
                                           hardware_id=self.get_namespace()))
        if self.publish_clock:
            self.pub_clock.publish(Clock(clock=ns_to_stamp(self.physics_steps * 1_000_000_000 // PHYSICS_STEPS_PER_S)))

    def destroy_node(self) -> None:
        self.env.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(SimNode, "sim_node", args)


if __name__ == "__main__":
    raise SystemExit(main())
