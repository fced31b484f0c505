"""A deliberately wrong arm driver for tests/ros/test_check_driver.py: the stand-in driver
(tests/ros/kinematic_arm_driver.py) with faults a driver written from loose docs could have. Each
breaks one rule of kuka_rl/ros/driver_rules.py:

- R7 and R16: "pointing down" read as pi about x, (1, 0, 0, 0): yaw 0 at the start instead of pi, and
  the wrist turned about world +z (a positive angular.z raises the yaw);
- R3: every episode's object is 10, a held-out object (not in the default set);
- R5: every reset is stamped 5 s after the epoch, older than the commands before it;
- R17: stale and duplicate commands are executed;
- SHOULDs: hardware_id 'bogus' (R23), booleans written 'True'/'False' (R21), joint_states with 2 names (R25).

And one accepted variant: the reset's answers are published after the response, not before (R4).

Run: ``python -m tests.ros.faulty_arm_driver --ros-args -r __ns:=/arm0``.
"""

from __future__ import annotations

import json

import numpy as np

from kuka_rl.ros import contract
from kuka_rl.ros.messages import joint_state_msg, ns_to_stamp, pose_msg, status_msg
from kuka_rl.ros.node_main import run_node
from tests.ros.kinematic_arm_driver import KinematicArmDriver, _quat_mul, _yaw_quat, joint_positions

RESET_STAMP_NS = 5_000_000_000
HELD_OUT_OBJECT = 10
PI_ABOUT_X = (1.0, 0.0, 0.0, 0.0)
REPLY_DELAY_S = 0.05  # the reset's answers follow the response by this much


class FaultyArmDriver(KinematicArmDriver):
    def __init__(self) -> None:
        super().__init__()
        self.object_ids = (HELD_OUT_OBJECT,)
        self.resetting = False
        self.pending: list = []  # one-shot timers of deferred reset answers

    def _on_reset(self, request, response):
        self.resetting = True
        try:
            response = super()._on_reset(request, response)
        finally:
            self.resetting = False
        info = json.loads(response.message)
        info["stamp"] = {"sec": RESET_STAMP_NS // 1_000_000_000, "nanosec": RESET_STAMP_NS % 1_000_000_000}
        response.message = json.dumps(info)
        return response

    def _on_command(self, msg) -> None:
        self.last_cmd_ns = -1  # forgets the last accepted stamp: stale and duplicate commands run
        super()._on_command(msg)

    def _publish(self, stamp_ns: int, ee: np.ndarray, wrist_yaw: float, object_position=None) -> None:
        if not self.resetting:
            self._publish_wrongly(stamp_ns, ee, wrist_yaw, object_position)
            return
        answer = (RESET_STAMP_NS, ee.copy(), wrist_yaw, object_position)

        def later() -> None:
            timer.cancel()
            self.destroy_timer(timer)
            self.pending.remove(timer)
            self._publish_wrongly(*answer)

        timer = self.create_timer(REPLY_DELAY_S, later)
        self.pending.append(timer)

    def _publish_wrongly(self, stamp_ns: int, ee: np.ndarray, wrist_yaw: float, object_position=None) -> None:
        self.last_answer_ns = stamp_ns
        stamp = ns_to_stamp(stamp_ns)
        obj = self.object_position if object_position is None else object_position
        positions = joint_positions(ee, wrist_yaw, self.finger)
        self.pub_joints.publish(joint_state_msg(self.joint_names[:2], positions[:2], stamp))
        self.pub_gripper.publish(pose_msg(ee, _quat_mul(_yaw_quat(wrist_yaw), PI_ABOUT_X), stamp))
        self.pub_object.publish(pose_msg(obj, _yaw_quat(self.object_yaw), stamp))
        values = {"episode": self.episode, **self.last, **self.counters}
        values = {k: (str(v) if isinstance(v, bool) else v) for k, v in values.items()}  # 'True', 'False'
        self.pub_status.publish(status_msg(contract.EPISODE_STATUS_NAME, values, stamp, hardware_id="bogus"))


def main(args: list[str] | None = None) -> int:
    return run_node(FaultyArmDriver, "faulty_arm_driver", args)


if __name__ == "__main__":
    raise SystemExit(main())
