"""sim_node as a real process on real DDS: reset, lock-step stamps, refused and malformed commands."""

import json

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from kuka_rl.ros import qos
from kuka_rl.ros.messages import action_to_twist, episode_status_from_msg, ns_to_stamp, stamp_to_ns, status_from_msg
from tests.ros.graph import Graph

NS = "/arm7"


def test_sim_node_answers_in_lock_step_and_refuses_bad_commands():
    with Graph() as g:
        sim = g.start("sim_node.sim_node", namespace=NS, params={"seed": 1})
        sim.wait_for_log("ready", timeout=30)
        with g.client() as c:
            status = c.collect(DiagnosticArray, f"{NS}/episode_status", qos.STATE)
            gripper = c.collect(PoseStamped, f"{NS}/gripper_pose", qos.STATE)
            objects = c.collect(PoseStamped, f"{NS}/object_pose", qos.STATE)
            joints = c.collect(JointState, f"{NS}/joint_states", qos.STATE)
            clock = c.collect(Clock, "/clock", qos.CLOCK)
            cmd = c.node.create_publisher(TwistStamped, f"{NS}/ee_cmd", qos.COMMAND)
            reset = c.node.create_client(Trigger, f"{NS}/reset_episode")
            assert c.spin_until(lambda: reset.service_is_ready() and cmd.get_subscription_count() > 0
                                and c.node.count_publishers(f"{NS}/episode_status") > 0, 20)

            response = c.call(reset, Trigger.Request(), timeout=10)
            assert response.success
            info = json.loads(response.message)
            reset_ns = info["stamp"]["sec"] * 10**9 + info["stamp"]["nanosec"]
            assert c.spin_until(lambda: status and gripper and objects and joints, 10)
            assert {stamp_to_ns(m.header.stamp) for m in (status[-1], gripper[-1], objects[-1], joints[-1])} == {
                reset_ns}
            first = episode_status_from_msg(status[-1])
            assert (first.step, first.done, first.object_id) == (0, False, info["object_id"])
            assert len(joints[-1].name) == len(joints[-1].position) == 14

            def send(stamp_ns, action=(0.0, 0.0, 0.0), frame="world", nan=False):
                msg = action_to_twist(action, True, ns_to_stamp(stamp_ns))
                msg.header.frame_id = frame
                if nan:
                    msg.twist.linear.x = float("nan")
                cmd.publish(msg)

            def answered(stamp_ns):
                return c.spin_until(lambda: all(any(stamp_to_ns(m.header.stamp) == stamp_ns for m in topic)
                                                for topic in (status, gripper, objects, joints)), 10)

            t1 = reset_ns + 1000
            send(t1, (1.0, 0.0, 0.0))
            assert answered(t1)
            answer = next(m for m in status if stamp_to_ns(m.header.stamp) == t1)
            assert episode_status_from_msg(answer).step == 1
            n = len(status)
            send(t1)  # duplicate
            send(t1 - 500)  # stale
            send(t1 + 10, nan=True)  # malformed: NaN
            send(t1 + 20, frame="tool0")  # malformed: wrong frame
            c.spin_for(0.5)
            assert len(status) == n  # none of them was answered
            t2 = t1 + 30
            send(t2)
            assert answered(t2)
            values = status_from_msg(status[-1], "episode")
            assert values["commands_refused"] == "2" and values["commands_malformed"] == "2"
            assert values["commands_accepted"] == "2" and values["step"] == "2"
            assert sim.alive()
            # sim time: settle (1 + 500 steps) + two actions of 80 physics steps, 1/240 s each
            want_ns = (501 + 160) * 10**9 // 240
            assert c.spin_until(lambda: clock and stamp_to_ns(clock[-1].clock) == want_ns, 5), clock[-1]
        assert "ee_cmd refused" in sim.log() and "malformed ee_cmd" in sim.log()
