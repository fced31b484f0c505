"""Swapping sim_node for a real arm driver: a stand-in driver that is not PyBullet (a kinematic model,
tests/ros/kinematic_arm_driver.py) speaks only the documented contract, and an unmodified actor_node and
learner_node complete episodes against it. This proves the contract is sufficient, not that a real iiwa
works (docs/real-robot.md)."""

import json
import re
from pathlib import Path

import yaml
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from std_srvs.srv import Trigger

from kuka_rl.ros import contract, qos
from kuka_rl.ros.messages import action_to_twist, episode_status_from_msg, ns_to_stamp, status_from_msg
from tests.ros.graph import REPO, Graph

DRIVER = "tests.ros.kinematic_arm_driver"
#: topics/services every node has (ROS internals), not part of the contract
_BUILTIN = re.compile(r"^/(rosout|parameter_events)$|/(describe|get|list|set)_parameters(_atomically)?$"
                      r"|/get_parameter_types$|/get_type_description$")


def write_config(directory: Path, episodes: int) -> Path:
    params = {"method": "ddpg", "agent": "ddpg", "agent_params": {"hidden_sizes": [16, 16]}, "episodes": episodes,
              "batch_size": 16, "buffer_capacity": 2000, "warmup_steps": 16, "updates_per_step": 1.0,
              "replay": "uniform", "checkpoint_every": 1000, "tensorboard": False}
    data = {"sim_node": {"ros__parameters": {"objects": "default", "height_hack": True}},
            "actor_node": {"ros__parameters": {"explore": True, "sim_timeout_s": 10.0}},
            "learner_node": {"ros__parameters": params}}
    path = directory / "swap.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_the_driver_imports_neither_pybullet_nor_sim_node():
    source = (REPO / "tests" / "ros" / "kinematic_arm_driver.py").read_text()
    assert not re.search(r"^\s*(import|from)\s+pybullet", source, re.MULTILINE)
    modules = re.findall(r"^\s*(?:import|from)\s+(\S+)", source, re.MULTILINE)
    assert modules and not [m for m in modules if m.split(".")[0] in ("pybullet", "sim_node")]


def test_unmodified_actor_completes_episodes_against_a_kinematic_driver(tmp_path):
    episodes, ns = 6, "/arm0"
    config = write_config(tmp_path, episodes)
    out = tmp_path / "run"
    with Graph() as g:
        driver = g.start(DRIVER, namespace=ns, params={"config": str(config), "seed": 1,
                                                       "max_command_age_s": 5.0, "motion_time_s": 0.01})
        with g.client() as c:
            answers = c.collect(DiagnosticArray, f"{ns}/episode_status", qos.STATE)
            actor_status = c.collect(DiagnosticArray, f"{ns}/actor_status", qos.STATUS)
            # hear the driver before the actor starts: on a loaded machine 6 episodes can end before discovery
            assert c.spin_until(lambda: c.node.count_publishers(f"{ns}/episode_status") > 0, 30), driver.log()
            actor = g.start("actor_node.actor_node", namespace=ns, params_file=config,
                            params={"config": str(config), "episodes": episodes, "status_period_s": 0.2})
            # hear the actor before the learner starts: the actor cannot finish (nor exit) before the learner
            # has its episodes, so its last status reaches this client however slow discovery is
            assert c.spin_until(lambda: actor_status, 30), actor.log()
            learner = g.start("learner_node.learner_node", params_file=config,
                              params={"config": str(config), "out": str(out), "weights_every": 5,
                                      "metrics_period_s": 0.2})
            assert c.spin_until(lambda: not learner.alive(), 35), (learner.log()[-2000:], actor.log()[-2000:],
                                                                   driver.log()[-2000:])

            # the driver speaks only the contract: its topics and services, with their types
            node = c.node
            want = {(f"{ns}/{e.name}" if not e.name.startswith("/") else e.name, e.type)
                    for e in contract.CONTRACT}
            got = set()
            for name, types in (node.get_publisher_names_and_types_by_node("kinematic_arm_driver", ns)
                                + node.get_subscriber_names_and_types_by_node("kinematic_arm_driver", ns)
                                + node.get_service_names_and_types_by_node("kinematic_arm_driver", ns)):
                if not _BUILTIN.search(name):
                    got |= {(name, t) for t in types}
            assert got and got <= want, got - want
            assert {n for n, _ in got} == {f"{ns}/{n}" for n in (contract.JOINT_STATES, contract.GRIPPER_POSE,
                                                                 contract.OBJECT_POSE, contract.EPISODE_STATUS,
                                                                 contract.EE_CMD, contract.RESET_EPISODE)}
            # the actor accepted every message of the driver: nothing rejected, no timeout
            assert c.spin_until(lambda: actor_status and status_from_msg(
                actor_status[-1], contract.ACTOR_STATUS_NAME)["state"] == "finished", 10), actor.log()[-2000:]
            values = status_from_msg(actor_status[-1], contract.ACTOR_STATUS_NAME)
            assert json.loads(values["messages_rejected"]) == {} and values["sim_timeouts"] == "0"
            assert values["episodes_sent"] == str(episodes) and values["episodes_dropped"] == "0"
        assert learner.wait(timeout=5) == 0

        summary = json.loads((out / "summary.json").read_text())
        assert summary["episodes_received"] == episodes and summary["episodes_rejected"] == 0
        assert summary["episodes_missing"] == 0 and summary["updates"] > 0
        session = re.search(r"session ([0-9a-f]+)", actor.log()).group(1)
        assert summary["actors"][f"arm0/{session}"]["seqs"] == list(range(episodes))
        sent = [int(s) for s in re.findall(r"episode sent: seq=(\d+)", actor.log())]
        assert sent == list(range(episodes))
        # lock-step: every command the actor sent was accepted, none refused or malformed
        last = status_from_msg(answers[-1], contract.EPISODE_STATUS_NAME)
        assert set(last) == set(contract.EPISODE_STATUS_KEYS)
        assert last["commands_refused"] == "0" and last["commands_malformed"] == "0"
        assert int(last["resets"]) >= episodes and int(last["commands_accepted"]) >= episodes
        assert "Traceback" not in actor.log() + driver.log()


def test_driver_grasp_detector_lock_step_and_refusals(tmp_path):
    """The stand-in's own behaviour: a grasp over the object succeeds, stale/duplicate commands are refused."""
    config = write_config(tmp_path, 1)
    ns = "/arm9"
    with Graph() as g:
        driver = g.start(DRIVER, namespace=ns, params={"config": str(config), "seed": 6})
        with g.client() as c:
            reset = c.node.create_client(Trigger, f"{ns}/reset_episode")
            pub = c.node.create_publisher(TwistStamped, f"{ns}/ee_cmd", qos.COMMAND)
            poses = {"gripper": c.collect(PoseStamped, f"{ns}/gripper_pose", qos.STATE),
                     "object": c.collect(PoseStamped, f"{ns}/object_pose", qos.STATE)}
            status = c.collect(DiagnosticArray, f"{ns}/episode_status", qos.STATE)
            assert c.spin_until(lambda: reset.service_is_ready() and pub.get_subscription_count() > 0
                                and all(c.node.count_publishers(f"{ns}/{t}") > 0 for t in (
                                    contract.GRIPPER_POSE, contract.OBJECT_POSE, contract.EPISODE_STATUS)), 15), \
                driver.log()

            def answer(stamp_ns):
                assert c.spin_until(lambda: status and status[-1].header.stamp == ns_to_stamp(stamp_ns)
                                    and poses["object"] and poses["object"][-1].header.stamp == ns_to_stamp(stamp_ns)
                                    and poses["gripper"][-1].header.stamp == ns_to_stamp(stamp_ns), 30), driver.log()
                return episode_status_from_msg(status[-1])

            successes, episodes = 0, []
            for _ in range(3):
                # generous, and sent again if unanswered: in a loaded suite one reset went unanswered for 5 s (Fast
                # DDS drops a response when the client's reply reader has not matched yet: then that reset did run)
                info = json.loads(c.call(reset, Trigger.Request(), timeout=10, attempts=3).message)
                episodes.append(info["episode"])
                stamp = info["stamp"]["sec"] * 1_000_000_000 + info["stamp"]["nanosec"]
                assert answer(stamp).step == 0
                done = False
                while not done:  # steer over the object; the height hack lowers the gripper each action
                    g_pos, o_pos = poses["gripper"][-1].pose.position, poses["object"][-1].pose.position
                    dv = contract.LINEAR_SPEED_PER_UNIT * contract.ACTION_PERIOD_S
                    a = [max(-1.0, min(1.0, (o_pos.x - g_pos.x) / dv)), max(-1.0, min(1.0, (o_pos.y - g_pos.y) / dv)),
                         0.0]
                    stamp += 1_000_000
                    pub.publish(action_to_twist(a, True, ns_to_stamp(stamp)))
                    done = answer(stamp).done
                    pub.publish(action_to_twist(a, True, ns_to_stamp(stamp)))  # duplicate: refused
                final = episode_status_from_msg(status[-1])
                g_pos, o_pos = poses["gripper"][-1].pose.position, poses["object"][-1].pose.position
                reachable = abs(o_pos.x - g_pos.x) <= 0.03 and abs(o_pos.y - g_pos.y) <= 0.03
                assert final.grasp_success == reachable and (final.reward == 1.0) == reachable
                assert g_pos.z <= 0.1 or final.step == contract.MAX_EPISODE_STEPS
                successes += reachable

            def refused() -> int:
                return int(status_from_msg(status[-1], contract.EPISODE_STATUS_NAME)["commands_refused"])

            c.spin_until(lambda: refused() >= 3, 30)  # at least one duplicate per episode (the last one)
            assert refused() >= 3
            values = status_from_msg(status[-1], contract.EPISODE_STATUS_NAME)
            assert values["commands_malformed"] == "0"
            if episodes == [1, 2, 3]:  # no reset was sent twice: the seed's scenes
                assert 0 < successes < 3, "seed 6: objects 1 and 3 lie in the workspace, object 2 (x = 0.696) does not"
