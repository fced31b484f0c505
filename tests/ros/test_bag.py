"""Bags on real DDS: `kuka_rl launch --record` of a short run holds each episode the learner received exactly
once, its metadata.yaml agrees with the MCAP file, and `bag play` trains a fresh learner from it; a recorder
stopped by SIGINT leaves a complete bag, one killed outright an MCAP file `bag info` still reads."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from kuka_rl.devtools import bag
from tests.ros.graph import REPO, Graph, new_domain_id, ros_env
from tests.ros.test_graph import write_config

CHATTER = [sys.executable, str(Path(__file__).resolve().parent / "fixtures" / "chatter.py")]
KUKA_RL = [sys.executable, "-m", "kuka_rl.cli"]
LABEL_RE = re.compile(r"transitions actor=(\S+) session=(\S+) seq=(\d+)")


def read_bag(mcap: Path) -> list[tuple[str, int, object]]:
    """(topic, log time, decoded message) of every message, read with the MCAP project's ROS 2 decoder."""
    with mcap.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_summary() is not None  # a complete file: summary and footer
        return [(c.topic, m.log_time, d) for _, c, m, d in reader.iter_decoded_messages(log_time_order=True)]


def episode_keys(messages) -> list[tuple[str, int]]:
    keys = []
    for topic, _, msg in messages:
        if topic == "/episodes":
            actor, session, seq = LABEL_RE.match(msg.layout.dim[0].label).groups()
            keys.append((f"{actor}/{session}", int(seq)))
    return keys


def received_keys(summary: dict) -> set[tuple[str, int]]:
    return {(stream, seq) for stream, s in summary["actors"].items() for seq in s["seqs"]}


class Output:
    """A child's merged output, collected by a thread, to wait for lines without fixed sleeps."""

    def __init__(self, argv: list[str], env: dict[str, str]) -> None:
        self.proc = subprocess.Popen(argv, env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, start_new_session=True)
        self.text = ""
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.text += line

    def wait_for(self, pattern: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not re.search(pattern, self.text, re.M):
            assert time.monotonic() < deadline and self.proc.poll() is None, f"no {pattern!r} in:\n{self.text}"
            time.sleep(0.05)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=10)
        self._thread.join(timeout=5)


def test_launch_record_holds_each_received_episode_once_and_plays_back_to_a_learner(tmp_path):
    # 16 episodes: the recorder hears a node only once DDS discovery has matched it (as ros2 bag record), which
    # took the whole of a 6-episode run for the sim under a loaded suite (2026-12-25: no sim topic in the bag)
    config = write_config(tmp_path, episodes=16, hidden=(16, 16))
    out = tmp_path / "run"
    env = ros_env(new_domain_id())
    launch = subprocess.run(KUKA_RL + ["launch", str(config), "--out", str(out), "--record"], env=env, cwd=REPO,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, timeout=300)
    assert launch.returncode == 0, launch.stdout[-4000:]
    assert re.search(r"^\[bag_recorder\] \[bag\] wrote ", launch.stdout, re.M), launch.stdout[-4000:]
    summary = json.loads((out / "summary.json").read_text())
    received = received_keys(summary)
    assert len(received) == summary["episodes_received"] == 16

    bag_dir = out / "bag"
    messages = read_bag(bag_dir / "bag_0.mcap")
    keys = episode_keys(messages)
    assert len(keys) == len(set(keys))  # none twice
    assert received <= set(keys)  # every episode the learner received, once
    last_received = {stream: max(seq for s, seq in received if s == stream) for stream, _ in received}
    assert all(seq > last_received.get(stream, -1) for stream, seq in set(keys) - received)  # only after the budget

    counts = Counter(topic for topic, _, _ in messages)
    arm_topics = ("joint_states", "gripper_pose", "object_pose", "episode_status", "ee_cmd", "actor_status")
    recorder_lines = "\n".join(line for line in launch.stdout.splitlines() if "[bag" in line)
    assert all(counts[f"/arm0/{name}"] > 0 for name in arm_topics), f"{counts}\n{recorder_lines}"
    meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9 and meta["relative_file_paths"] == ["bag_0.mcap"]
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]} == {
        name: counts[name] for name in (a.split(":")[0] for a in _record_arguments(launch.stdout))}
    assert meta["message_count"] == len(messages)
    times = [t for _, t, _ in messages]
    assert meta["starting_time"]["nanoseconds_since_epoch"] == min(times)
    assert meta["duration"]["nanoseconds"] == max(times) - min(times)
    episodes_meta = next(t["topic_metadata"] for t in meta["topics_with_message_count"]
                         if t["topic_metadata"]["name"] == "/episodes")
    assert {q["reliability"] for q in episodes_meta["offered_qos_profiles"]} == {"reliable"}  # the actor's, seen

    info = subprocess.run(KUKA_RL + ["bag", "info", str(bag_dir)], cwd=REPO, capture_output=True, text=True,
                          timeout=60)
    assert info.returncode == 0, info.stderr
    assert re.search(rf"Topic: /episodes +\| Type: std_msgs/msg/Float32MultiArray \| Count: {len(keys)} \|",
                     info.stdout), info.stdout
    assert re.search(rf"^Messages: +{len(messages)}$", info.stdout, re.M) and "Note:" not in info.stdout

    # offline training from the bag: a fresh learner whose budget is the bag's episodes gets every one of them
    offline = tmp_path / "offline"
    offline.mkdir()
    config2 = write_config(offline, episodes=len(keys), hidden=(16, 16))
    with Graph() as g:
        learner = g.start("learner_node.learner_node", params_file=config2,
                          params={"config": str(config2), "out": str(offline / "run")})
        play_log = tmp_path / "play.log"  # a file, so that a play that overruns still shows how far it got
        with play_log.open("w") as log:
            try:
                play = subprocess.run(KUKA_RL + ["bag", "play", str(bag_dir), "--topics", "/episodes", "--rate", "4",
                                                 "--wait", "120"], env=g.env, cwd=REPO, stdout=log,
                                      stderr=subprocess.STDOUT, text=True, timeout=240)
            except subprocess.TimeoutExpired:
                pytest.fail(f"bag play overran 240 s; its output:\n{play_log.read_text()[-3000:]}")
        played = play_log.read_text()
        assert play.returncode == 0, played
        assert "[bag] /episodes: 1 subscriber(s)" in played  # the learner, matched before the first message
        assert f"played {len(keys)} messages (/episodes {len(keys)})" in played
        assert learner.wait(timeout=60) == 0, learner.log()[-3000:]
    summary2 = json.loads((offline / "run" / "summary.json").read_text())
    assert received_keys(summary2) == set(keys) and summary2["episodes_rejected"] == 0


def _record_arguments(launch_output: str) -> list[str]:
    """The topics the launcher gave the recorder, from its '[bag] recording ... to' line."""
    line = re.search(r"^\[bag_recorder\] \[bag\] recording (.+) to \S+$", launch_output, re.M).group(1)
    return line.split(", ")


def test_sigint_leaves_a_complete_bag_and_sigkill_a_file_bag_info_reads(tmp_path):
    env = ros_env(new_domain_id())
    talker = Output(CHATTER + ["talk", "--rate", "20", "--latched", "/status"], env)
    stopped = Output(KUKA_RL + ["bag", "record", "-o", str(tmp_path / "stopped"), "--all"], env)
    killed = Output(KUKA_RL + ["bag", "record", "-o", str(tmp_path / "killed"),
                               "/joint_states:sensor_msgs/msg/JointState"], env)
    try:
        stopped.wait_for(r"^\[bag\] recording /status \(std_msgs/msg/String\)$", 60)
        killed.wait_for(r"^\[bag\] recording /joint_states \(", 60)
        files = [tmp_path / "killed" / "killed_0.mcap", tmp_path / "stopped" / "stopped_0.mcap"]
        deadline = time.monotonic() + 60  # both have 20 on disk (flushed chunks): the --all one may subscribe later
        while any(bag.scan_mcap(f)[0].get("/joint_states", ("", 0))[1] < 20 for f in files):
            assert time.monotonic() < deadline, killed.text + stopped.text
            time.sleep(0.2)
        stopped.proc.send_signal(signal.SIGINT)
        assert stopped.proc.wait(timeout=20) == 0, stopped.text
        killed.proc.kill()
        killed.proc.wait(timeout=10)
    finally:
        for child in (stopped, killed, talker):
            child.stop()

    info = bag.bag_info(tmp_path / "stopped")
    assert info.notes == []  # metadata.yaml agrees with a complete file
    messages = read_bag(tmp_path / "stopped" / "stopped_0.mcap")
    counts = Counter(topic for topic, _, _ in messages)
    recorded = {t.name: t for t in info.topics}
    assert {name: t.message_count for name, t in recorded.items()} == {name: counts[name] for name in recorded}
    assert counts["/joint_states"] >= 20 and counts["/status"] == 1  # the latched message, once
    assert [q["durability"] for q in recorded["/status"].offered_qos_profiles] == ["transient_local"]
    assert [msg.data for topic, _, msg in messages if topic == "/status"] == ["latched hello"]
    assert f"wrote {tmp_path / 'stopped'}: {len(messages)} messages" in stopped.text

    assert not (tmp_path / "killed" / "metadata.yaml").exists()
    info = bag.bag_info(tmp_path / "killed")
    assert {t.name: t.type for t in info.topics} == {"/joint_states": "sensor_msgs/msg/JointState"}
    assert info.topics[0].message_count >= 20
    assert any("truncated" in note for note in info.notes) and any("no metadata.yaml" in n for n in info.notes)


def test_a_typed_topic_is_recorded_from_a_best_effort_publisher(tmp_path):
    """A typed topic is subscribed reliable before any publisher is known; a driver publishing sensor-data QoS
    (best-effort) never matches that, so the recorder subscribes again best-effort once it sees one."""
    env = ros_env(new_domain_id())
    recorder = Output(KUKA_RL + ["bag", "record", "-o", str(tmp_path / "driver"),
                                 "/joint_states:sensor_msgs/msg/JointState"], env)
    try:
        recorder.wait_for(r"^\[bag\] subscribed", 60)
        talker = Output(CHATTER + ["talk", "--rate", "20", "--best-effort"], env)
        try:
            recorder.wait_for(r"^\[bag\] /joint_states: a best-effort publisher: subscribing best-effort$", 60)
            deadline = time.monotonic() + 60
            mcap = tmp_path / "driver" / "driver_0.mcap"
            while bag.scan_mcap(mcap)[0].get("/joint_states", ("", 0))[1] < 20:
                assert time.monotonic() < deadline, recorder.text
                time.sleep(0.2)
            recorder.proc.send_signal(signal.SIGINT)
            assert recorder.proc.wait(timeout=20) == 0, recorder.text
        finally:
            talker.stop()
    finally:
        recorder.stop()
    (topic,) = bag.bag_info(tmp_path / "driver").topics
    assert topic.message_count >= 20
    assert [q["reliability"] for q in topic.offered_qos_profiles] == ["best_effort"]
    assert recorder.text.count("subscribing best-effort") == 1  # once: the new subscription matches
