"""Issue 11's attacks against real graphs (real processes, isolated domains): no single message stalls or
hijacks training, and every attack is counted.

- ``test_a_graph_under_every_attack_...``: learner + sim + actor (tests/ros/graph.py), no run key; the
  attacks in turn, each checked as counted and survived (the actor keeps finishing episodes, the
  learner keeps making updates), then the run finishes its budget.
- ``test_a_default_launch_is_private_...``: ``kuka_rl launch`` as the user runs it (ROS_AUTOMATIC_DISCOVERY_RANGE
  unset): LOCALHOST discovery on a non-zero domain, the topic tools reach it with the env line it prints,
  a run key it makes keeps forged episodes and weights out of the budget and the policy, and a sim that
  hangs (SIGSTOP) makes the pair stall and the launcher restart it, after which the run finishes.
"""

from __future__ import annotations

import array
import json
import os
import re
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import torch
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, TwistStamped
from std_msgs.msg import Float32MultiArray, UInt8MultiArray

from kuka_rl.agents import make_agent
from kuka_rl.config import agent_kwargs, load_config
from kuka_rl.ros import contract, qos
from kuka_rl.ros.messages import (
    Acks,
    MessageRejected,
    acks_msg,
    action_to_twist,
    bounded_subscription,
    encode_policy,
    episode_msg,
    ns_to_stamp,
    parse_acks,
    pose_msg,
    status_from_msg,
    weights_msg,
)
from kuka_rl.training.episode import Episode
from kuka_rl.training.learning import layout_from_config
from tests.ros.graph import REPO, Graph, RosClient, new_domain_id
from tests.ros.test_launch import Watched
from tests.ros.test_learner_node import _episode

NS = "/arm0"
DOWN = (1.0, 0.0, 0.0, 0.0)
FUTURE_NS = 10**15  # 10^6 s


def write_config(directory: Path, episodes: int, **actor) -> Path:
    learner = {"method": "ddpg", "agent": "ddpg", "agent_params": {"hidden_sizes": [16, 16]}, "episodes": episodes,
               "batch_size": 16, "buffer_capacity": 5000, "warmup_steps": 16, "updates_per_step": 1.0,
               "replay": "uniform", "checkpoint_every": 100_000, "tensorboard": False}
    data = {"sim_node": {"ros__parameters": {"objects": "default"}},
            "actor_node": {"ros__parameters": {"explore": True, "sim_timeout_s": 2.0, **actor}},
            "learner_node": {"ros__parameters": learner}}
    path = directory / "hostile.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def forged_success(seq: int, session: str) -> Episode:
    """A plausible episode (in the task's bounds, final_rel consistent) that claims a grasp."""
    episode = _episode(seq, session=session)
    episode.reward[-1] = 1.0
    return episode


def policy_like(config_path: Path, fill: float | None) -> dict[str, torch.Tensor]:
    """Tensors with the actor's names and shapes: ``fill`` (NaN) everywhere, or random finite values."""
    config = load_config(config_path)
    layout = layout_from_config(config)
    state = make_agent("ddpg", layout.obs_dim, layout.action_dim, seed=1, **agent_kwargs(config)).policy_state_dict()
    return {k: torch.full_like(v, fill) if fill is not None else torch.randn_like(v) for k, v in state.items()}


class Watch:
    """The latest /learner/metrics and actor_status (JSON values decoded) and the sim's episode_status,
    the last through a size-bounded subscription (the test publishes 60,000-entry arrays there too)."""

    def __init__(self, client: RosClient, sim: bool = True) -> None:
        self.client = client
        self.metrics = client.collect(DiagnosticArray, contract.LEARNER_METRICS, qos.STATUS)
        self.status = client.collect(DiagnosticArray, f"{NS}/actor_status", qos.STATUS)
        self.episode_status: list = []
        if sim:
            bounded_subscription(client.node, DiagnosticArray, f"{NS}/episode_status", self.episode_status.append,
                                 qos.STATE, contract.MAX_BYTES[contract.EPISODE_STATUS], lambda error: None)

    @staticmethod
    def _decoded(values: dict) -> dict:
        out = {}
        for key, text in values.items():
            try:
                out[key] = json.loads(text)
            except ValueError:
                out[key] = text
        return out

    def learner(self) -> dict:
        return self._decoded(status_from_msg(self.metrics[-1], contract.LEARNER_STATUS_NAME)) if self.metrics else {}

    def actor(self) -> dict:
        return self._decoded(status_from_msg(self.status[-1], contract.ACTOR_STATUS_NAME)) if self.status else {}

    def sim(self) -> dict:
        return self._decoded(status_from_msg(self.episode_status[-1], contract.EPISODE_STATUS_NAME)) \
            if self.episode_status else {}

    def until(self, predicate, timeout: float, what: str, logs=()) -> None:
        def safe() -> bool:
            try:
                return bool(predicate())
            except (KeyError, IndexError, TypeError):
                return False

        if not self.client.spin_until(safe, timeout):
            tails = "\n".join(process.log()[-2500:] for process in logs)
            raise AssertionError(f"{what} within {timeout} s; learner {self.learner()}\nactor {self.actor()}\n"
                                 f"sim {self.sim()}\n{tails}")


def now_ns(client: RosClient) -> int:
    return client.node.get_clock().now().nanoseconds


def test_a_graph_under_every_attack_finishes_its_budget_and_keeps_training(tmp_path):
    budget = 60
    config = write_config(tmp_path, budget)
    out = tmp_path / "run"
    with Graph() as g:
        learner = g.start("learner_node.learner_node", params_file=config,
                          params={"config": str(config), "out": str(out), "weights_every": 5,
                                  "metrics_period_s": 0.2, "max_streams": 3})
        sim = g.start("sim_node.sim_node", namespace=NS, params_file=config, params={"config": str(config)})
        actor = g.start("actor_node.actor_node", namespace=NS, params_file=config,
                        params={"config": str(config), "status_period_s": 0.2})
        logs = (learner, sim, actor)
        with g.client() as c:
            watch = Watch(c)
            node = c.node
            pubs = {"episodes": node.create_publisher(Float32MultiArray, contract.EPISODES, qos.EPISODES),
                    "weights": node.create_publisher(UInt8MultiArray, contract.POLICY_WEIGHTS, qos.LATCHED),
                    "cmd": node.create_publisher(TwistStamped, f"{NS}/ee_cmd", qos.COMMAND),
                    "gripper": node.create_publisher(PoseStamped, f"{NS}/gripper_pose", qos.STATE),
                    "status": node.create_publisher(DiagnosticArray, f"{NS}/episode_status", qos.STATE),
                    "acks": node.create_publisher(UInt8MultiArray, contract.EPISODE_ACKS, qos.ACKS)}
            watch.until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values())
                        and watch.actor()["weights_version"] >= 1 and watch.actor()["next_seq"] >= 2
                        and watch.sim(), 90, "the graph was not up and training", logs)

            def episodes_go_on(count: int = 3) -> None:
                """The actor keeps finishing episodes: the last attack did not stall it."""
                start = watch.actor()["next_seq"]
                watch.until(lambda: watch.actor()["next_seq"] >= start + count, 60, "the actor stalled", logs)

            # ---- /episodes: one of 3e38s, 70 fresh fake sessions of "successes", an oversized array
            updates_before = watch.learner()["updates"]
            huge = _episode(0, session="dead")
            huge.obs[0, 0] = 3e38
            acks: list[Acks] = []

            def on_acks(msg: UInt8MultiArray) -> None:
                try:
                    acks.append(parse_acks(msg))
                except MessageRejected:  # the forged acks this test sends below
                    pass

            node.create_subscription(UInt8MultiArray, contract.EPISODE_ACKS, on_acks, qos.ACKS)
            pubs["episodes"].publish(episode_msg(huge))
            # refused for what it holds, it is settled: acknowledged, so a real sender would not resend it
            watch.until(lambda: any(a.stream == huge.stream and a.ranges[0][0] <= 0 < a.ranges[0][1]
                                    for a in acks if a.ranges),
                        60, "the refused episode was not acknowledged", logs)
            for k in range(70):
                pubs["episodes"].publish(episode_msg(forged_success(0, session=f"f{k:03x}")))
            oversized = Float32MultiArray(data=array.array("f", bytes(400_000)))
            pubs["episodes"].publish(oversized)
            want = {"implausible": 1, "too_many_streams": 69, "oversize": 1}  # actor, refused, 1 fake: max_streams 3
            watch.until(lambda: watch.learner()["rejected_by_reason"] == want
                        and watch.learner()["streams"]["live"] == 3, 60, "episode attacks not counted", logs)
            watch.until(lambda: watch.learner()["updates"] > updates_before + 20, 60, "training stopped", logs)
            assert watch.learner()["training_errors"] == 0

            # ---- /policy_weights: NaN in the learner's own session at version 999999999999, a finite forged
            # policy from another session, the old label; the actor keeps following the real learner
            session = watch.learner()["session"]
            version_before = watch.actor()["weights_version"]
            # the NaN forgery is stamped 1 s ahead (within the actor's 2 s future tolerance): weights the learner
            # publishes meanwhile are older, so it is judged on its payload, not refused as stale
            forged = [
                ("non_finite", weights_msg(encode_policy(policy_like(config, float("nan")), 1, "ddpg"),
                                           999_999_999_999, session, now_ns(c) + 10**9)),
                ("other_session", weights_msg(encode_policy(policy_like(config, None), 1, "ddpg"),
                                              999_999_999_999, "beef", now_ns(c))),
                ("layout", weights_msg(b"\0" * 64, 1)),
            ]
            forged[2][1].layout.dim[0].label = "version=999999999999"
            for reason, msg in forged:  # one at a time: the latched publisher keeps only the last
                pubs["weights"].publish(msg)
                watch.until(lambda reason=reason: watch.actor()["weights_rejected_by_reason"].get(reason, 0) >= 1,
                            60, f"forged weights ({reason}) not counted", logs)
            watch.until(lambda: version_before < watch.actor()["weights_version"] < 999_999_999_999
                        and watch.actor()["weights_session"] == session, 60, "the actor left the learner", logs)

            # ---- /episode_acks that would make the actor drop what the learner never stored: oversized, another
            # layout, overlapping ranges, stamped 10^6 s ahead; the actor's outbox keeps its episodes
            stream = f"arm0/{watch.actor()['session']}"
            everything = Acks(session, stream, True, now_ns(c), ((0, 10**9),))
            bad_acks = {"oversize": acks_msg(Acks(session, stream, False, now_ns(c),
                                                  tuple((2 * i, 2 * i + 1) for i in range(400)))),
                        "layout": acks_msg(everything), "ranges": acks_msg(Acks(session, stream, True, now_ns(c),
                                                                                 ((0, 5), (3, 9)))),
                        "future_stamp": acks_msg(Acks(session, stream, True, now_ns(c) + FUTURE_NS, ((0, 10**9),)))}
            bad_acks["layout"].layout.dim[0].label = f"acks stream={stream} done=1"
            for msg in bad_acks.values():
                pubs["acks"].publish(msg)
            want_acks = {f"{contract.EPISODE_ACKS}:{reason}": 1 for reason in bad_acks}
            watch.until(lambda: all(watch.actor()["messages_rejected"].get(k) == n for k, n in want_acks.items()), 60,
                        "forged acks not counted", logs)
            assert watch.actor()["episodes_lost"] == {} and watch.actor()["state"] != "finished"
            episodes_go_on()

            # ---- ee_cmd stamped 10^6 s ahead, then 1 s ahead (inside the tolerance), and a 5 MB frame_id
            timeouts, refused = watch.actor()["sim_timeouts"], watch.sim()["commands_refused"]
            pubs["cmd"].publish(action_to_twist((0.0, 0.0, 0.0), True, ns_to_stamp(now_ns(c) + FUTURE_NS)))
            watch.until(lambda: watch.sim()["commands_refused"] > refused, 60, "future ee_cmd not refused", logs)
            episodes_go_on()
            pubs["cmd"].publish(action_to_twist((1.0, 1.0, 0.0), True, ns_to_stamp(now_ns(c) + 10**9)))
            episodes_go_on()
            malformed = watch.sim()["commands_malformed"]
            huge_frame = action_to_twist((0.0, 0.0, 0.0), True, ns_to_stamp(now_ns(c)))
            huge_frame.header.frame_id = "x" * 5_000_000
            pubs["cmd"].publish(huge_frame)
            watch.until(lambda: watch.sim()["commands_malformed"] > malformed, 60, "oversized ee_cmd", logs)

            # ---- answers: 40 gripper_pose 1000 s ahead, 40 decoys 1.5 s ahead (inside the tolerance, valid),
            # 60,000-entry DiagnosticArrays on episode_status, a 3,000- and a 5,000,000-character frame_id
            for k in range(40):
                pubs["gripper"].publish(pose_msg((0.5, 0.0, 0.3), DOWN, ns_to_stamp(now_ns(c) + 10**12 + k)))
                c.spin_for(0.01)
            for k in range(40):
                pubs["gripper"].publish(pose_msg((0.5, 0.0, 0.3), DOWN, ns_to_stamp(now_ns(c) + 1_500_000_000 + k)))
                c.spin_for(0.01)
            episodes_go_on()
            flood = DiagnosticArray(status=[DiagnosticStatus(name="episode", values=[KeyValue(key="step", value="1")])
                                            for _ in range(60_000)])
            for _ in range(3):
                pubs["status"].publish(flood)
                c.spin_for(0.05)
            long_frame = pose_msg((0.5, 0.0, 0.3), DOWN, ns_to_stamp(now_ns(c)))
            long_frame.header.frame_id = "y" * 3000
            pubs["gripper"].publish(long_frame)
            long_frame.header.frame_id = "z" * 5_000_000
            pubs["gripper"].publish(long_frame)
            want = {"gripper_pose:future_stamp": 40, "episode_status:oversize": 3, "gripper_pose:frame": 1,
                    "gripper_pose:oversize": 1}
            watch.until(lambda: all(watch.actor()["messages_rejected"].get(k) == n for k, n in want.items()), 60,
                        "answer attacks not counted", logs)
            episodes_go_on()
            # at most the in-tolerance command's refusals cost a timeout
            assert watch.actor()["sim_timeouts"] - timeouts <= 2
            updates_after_attacks = watch.learner()["updates"]

        assert learner.wait(timeout=180) == 0, learner.log()[-3000:]
        summary = json.loads((out / "summary.json").read_text())
        assert summary["episodes_received"] == budget and summary["training_errors"] == 0
        assert summary["updates"] > updates_after_attacks
        assert {k: summary["rejected_by_reason"][k] for k in ("implausible", "too_many_streams", "oversize")} == {
            "implausible": 1, "too_many_streams": 69, "oversize": 1}
        assert sim.alive() and actor.wait(timeout=30) == 0  # through every attack; the learner's done acks end it
        for process in logs:  # nothing crashed, no sender string was logged whole
            text = process.log()
            assert "Traceback" not in text, text[-3000:]
            assert max(len(line) for line in text.splitlines()) < 1500, process.name
        assert "ahead of this node's clock" in sim.log()


def _pid(text: str, name: str, nth: int = 0) -> int:
    return int(re.findall(rf"\[launch\] started {re.escape(name)} \(pid (\d+)\)", text)[nth])


def _environ(pid: int, timeout_s: float = 10.0) -> dict[str, str]:
    """The child's environment, read until the kernel has set it: Popen returns when exec closes the child's
    close-on-exec pipe, a moment before the new image's environment is in place (it reads empty until then)."""
    deadline = time.monotonic() + timeout_s
    while not (raw := Path(f"/proc/{pid}/environ").read_bytes()) and time.monotonic() < deadline:
        time.sleep(0.01)
    return dict(e.decode(errors="replace").split("=", 1) for e in raw.split(b"\0") if b"=" in e)


def test_a_default_launch_is_private_authenticated_and_restarts_a_stalled_pair(tmp_path):
    budget = 30
    config = write_config(tmp_path, budget, sim_timeout_s=1.0, stall_timeout_s=10.0)
    out, key = tmp_path / "run", tmp_path / "keys" / "run.key"
    env = {k: v for k, v in os.environ.items() if k not in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS")}
    env.update(ROS_DOMAIN_ID=str(new_domain_id()), PYTHONUNBUFFERED="1",
               PYTHONPATH=os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    launcher = Watched([sys.executable, "-m", "kuka_rl.cli", "launch", str(config), "--out", str(out), "--run-key",
                        str(key), "--sigint-timeout", "3"], env)
    try:
        launcher.wait_for(r"reach it from another terminal with: ROS_DOMAIN_ID=\d+ "
                          r"ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST kuka_rl topic list", 30)
        line = re.search(r"with: (ROS_DOMAIN_ID=(\d+) ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) kuka_rl", launcher.text)
        domain = int(line.group(2))
        assert domain == int(env["ROS_DOMAIN_ID"]) != 0
        assert stat.S_IMODE(key.stat().st_mode) == 0o600
        launcher.wait_for(r"\[launch\] started arm0/actor_node", 30)
        for name in ("learner_node", "arm0/sim_node", "arm0/actor_node"):
            child = _environ(_pid(launcher.text, name))
            assert (child["ROS_DOMAIN_ID"], child["ROS_AUTOMATIC_DISCOVERY_RANGE"]) == (str(domain), "LOCALHOST")

        with RosClient(domain) as c:
            watch = Watch(c, sim=False)
            pub_episodes = c.node.create_publisher(Float32MultiArray, contract.EPISODES, qos.EPISODES)
            pub_weights = c.node.create_publisher(UInt8MultiArray, contract.POLICY_WEIGHTS, qos.LATCHED)
            watch.until(lambda: pub_episodes.get_subscription_count() and pub_weights.get_subscription_count()
                        and watch.learner()["episodes_received"] >= 1 and watch.actor(), 90,
                        f"the launched graph did not train\n{launcher.text[-4000:]}")
            os.kill(_pid(launcher.text, "arm0/sim_node"), signal.SIGSTOP)  # the sim hangs from now on

            # the tools reach the graph with the line the launcher printed (in parallel with what follows)
            tool_env = {k: v for k, v in env.items() if k != "ROS_DOMAIN_ID"}
            tool_env.update(dict(item.split("=", 1) for item in line.group(1).split()))
            node_list = [sys.executable, "-m", "kuka_rl.cli", "node", "list", "--wait", "10"]
            listing = subprocess.Popen(node_list, env=tool_env, cwd=REPO, stdout=subprocess.PIPE,
                                       stderr=subprocess.STDOUT, text=True)

            # forged weights (untagged, wrongly tagged) and episodes (70 fresh sessions of plausible
            # "successes", untagged; one with another key's tag): none gets past the tag
            session = watch.learner()["session"]
            payload = encode_policy(policy_like(config, None), 1, "ddpg")
            for reason, run_key in (("untagged", None), ("bad_tag", b"w" * 64)):
                pub_weights.publish(weights_msg(payload, 999_999_999_999, session, now_ns(c), run_key))
                watch.until(lambda reason=reason: watch.actor()["weights_rejected_by_reason"].get(reason) == 1, 60,
                            f"forged weights ({reason}) not refused")
            assert watch.actor()["weights_version"] < 999_999_999_999
            for k in range(70):
                pub_episodes.publish(episode_msg(forged_success(0, session=f"f{k:03x}")))
            pub_episodes.publish(episode_msg(forged_success(0, session="abc"), b"w" * 64))
            watch.until(lambda: watch.learner()["rejected_by_reason"] == {"untagged": 70, "bad_tag": 1}, 60,
                        "forged episodes not refused")
            # an untagged ack saying the learner has everything and is done: refused, the actor goes on
            pub_acks = c.node.create_publisher(UInt8MultiArray, contract.EPISODE_ACKS, qos.ACKS)
            forged_done = Acks(session, f"arm0/{watch.actor()['session']}", True, now_ns(c), ((0, 10**9),))
            watch.until(lambda: pub_acks.get_subscription_count() > 0, 30, "no ack subscriber")
            pub_acks.publish(acks_msg(forged_done))
            watch.until(lambda: watch.actor()["messages_rejected"].get(f"{contract.EPISODE_ACKS}:untagged") == 1, 60,
                        "a forged ack was not refused")

            # the hung sim: the actor reports the stall, exits, and the launcher restarts the pair
            watch.until(lambda: watch.actor()["stalled"] is True, 60, "no stall reported")
            assert watch.actor()["seconds_since_episode"] >= 10.0
        listed = listing.communicate(timeout=60)[0]
        if "/learner_node" not in listed.split():  # a loaded machine: the tool settled on the test's node first
            listed = subprocess.run(node_list, env=tool_env, cwd=REPO, capture_output=True, text=True,
                                    timeout=60).stdout
        assert "/learner_node" in listed.split(), listed
        launcher.wait_for(r"arm0/actor_node exited with code 75: restarting arm0/sim_node too \(group arm0\)", 30)
        launcher.wait_for(r"\[launch\] started arm0/sim_node", 30, count=2)
        assert launcher.proc.wait(timeout=180) == 0, launcher.text[-4000:]
        summary = json.loads((out / "summary.json").read_text())
        assert summary["episodes_received"] == budget and summary["updates"] > 0
        assert np.isfinite(summary["critic_loss"]) and summary["training_errors"] == 0
        assert summary["rejected_by_reason"] == {"untagged": 70, "bad_tag": 1}
        streams = list(summary["actors"])
        assert len(streams) == 2 and all(s.startswith("arm0/") for s in streams)  # before and after the restart
    finally:
        launcher.kill()  # its children die with it (PR_SET_PDEATHSIG), the stopped sim too
