"""Topic/node tools: the formatting helpers (plain pytest), then the `kuka_rl topic|node` commands as
subprocesses against the fixture talker (tests/ros/fixtures/chatter.py), each test on its own ROS_DOMAIN_ID."""

from __future__ import annotations

import itertools
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from kuka_rl.devtools import topic_tools as tools

FIXTURES = Path(__file__).resolve().parent / "fixtures"
REPO = Path(__file__).resolve().parents[2]
_domains = itertools.count()


def ros_env() -> dict[str, str]:
    """A fresh ROS_DOMAIN_ID per call (30..99, offset by pid so parallel sessions rarely collide)."""
    domain = 30 + (os.getpid() * 7 + next(_domains)) % 70
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                PYTHONUNBUFFERED="1")


# ------------------------------------------------------------------------------------------ pure helpers


def test_normalize_topic_and_hidden_names():
    assert tools.normalize_topic("joint_states") == "/joint_states"
    assert tools.normalize_topic("/arm0/joint_states/") == "/arm0/joint_states"
    with pytest.raises(tools.ToolError):
        tools.normalize_topic("/")
    assert tools.is_hidden_name("/_private/x") and tools.is_hidden_name("/a/_b")
    assert not tools.is_hidden_name("/arm0/joint_states")


def test_import_message_type_from_type_strings():
    from sensor_msgs.msg import JointState

    assert tools.import_message_type("sensor_msgs/msg/JointState") is JointState
    assert tools.import_message_type("sensor_msgs/JointState") is JointState
    for bad, fragment in [("no_such_pkg/msg/X", "not installed"), ("sensor_msgs/msg/Nope", "no message type"),
                          ("JointState", "invalid message type")]:
        with pytest.raises(tools.ToolError, match=fragment):
            tools.import_message_type(bad)


def test_format_message_nested_arrays_and_strings():
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 5
    msg.header.frame_id = ""
    msg.name = ["j1", "yes", "a: b"]
    msg.position = [0.5, float("nan"), float("-inf")]
    text = tools.format_message(msg)
    assert text.splitlines() == [
        "header:",
        "  stamp:",
        "    sec: 12",
        "    nanosec: 5",
        "  frame_id: ''",
        "name: [j1, 'yes', 'a: b']",
        "position: [0.5, .nan, -.inf]",
        "velocity: []",
        "effort: []",
    ]


def test_format_message_truncates_long_sequences_and_strings():
    from std_msgs.msg import Float64MultiArray, String, UInt8MultiArray

    msg = Float64MultiArray()
    msg.data = np.arange(1000, dtype=float).tolist()
    line = tools.format_message(msg, truncate_length=3).splitlines()[-1]
    assert line == "data: [0.0, 1.0, 2.0, ...]  # 1000 items, 3 shown"
    assert "999.0" in tools.format_message(msg, truncate_length=None)
    assert tools.format_message(msg, no_arr=True).splitlines()[-1] == "data: '<sequence type: double, length: 1000>'"
    raw = UInt8MultiArray(data=bytes(range(10)) * 100)  # safetensors-style payloads: uint8 arrays
    last = tools.format_message(raw, truncate_length=4).splitlines()[-1]
    assert last == "data: [0, 1, 2, 3, ...]  # 1000 items, 4 shown"
    assert tools.format_message(String(data="x" * 10), truncate_length=4) == "data: xxxx..."


def test_format_message_sequences_of_messages_fixed_arrays_and_empty():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from sensor_msgs.msg import CameraInfo
    from std_msgs.msg import Empty

    arr = DiagnosticArray(status=[DiagnosticStatus(level=b"\x01", name="sim", values=[KeyValue(key="k", value="v")])])
    lines = tools.format_message(arr).splitlines()
    i = lines.index("status:")
    assert lines[i + 1:i + 7] == ["- level: 1", "  name: sim", "  message: ''", "  hardware_id: ''", "  values:",
                                  "  - key: k"]
    assert lines[i + 7] == "    value: v"
    info = CameraInfo()
    info.k[0] = 2.5  # fixed-size arrays are numpy arrays
    assert "k: [2.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]" in tools.format_message(info).splitlines()
    assert tools.format_message(Empty()) == "{}"
    with pytest.raises(TypeError):
        tools.format_message(42)


def test_rate_stats_and_format():
    stats = tools.RateStats(window=3)
    assert stats.stats() is None
    for t in [0.0, 0.1, 0.3, 0.4, 0.5]:
        stats.add(t)
    s = stats.stats()  # the window keeps the last 3 periods: 0.2, 0.1, 0.1
    assert s["window"] == 3 and math.isclose(s["rate"], 3 / 0.4) and math.isclose(s["max"], 0.2)
    assert math.isclose(s["min"], 0.1) and s["std"] > 0
    assert tools.format_rate(s).startswith("average rate: 7.500\n\tmin: 0.100s max: 0.200s")
    with pytest.raises(ValueError):
        tools.RateStats(window=0)


def test_qos_choice_matches_publishers_and_endpoint_format():
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    volatile = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    qos = tools.choose_qos([latched])
    assert qos.durability == DurabilityPolicy.TRANSIENT_LOCAL and qos.reliability == ReliabilityPolicy.RELIABLE
    qos = tools.choose_qos([latched, volatile])
    assert qos.durability == DurabilityPolicy.VOLATILE and qos.reliability == ReliabilityPolicy.BEST_EFFORT
    assert tools.choose_qos([]).reliability == ReliabilityPolicy.RELIABLE
    profile = SimpleNamespace(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST, depth=7,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL, lifespan=Duration(seconds=2),
                              deadline="Infinite", liveliness=LivelinessPolicy.AUTOMATIC,
                              liveliness_lease_duration="Infinite")
    endpoint = SimpleNamespace(node_name="sim_node", node_namespace="/arm0", topic_type="std_msgs/msg/String",
                               endpoint_type=SimpleNamespace(name="PUBLISHER"), endpoint_gid=[1, 15, 255],
                               qos_profile=profile)
    text = tools.format_endpoint(endpoint)
    for line in ["Node name: sim_node", "Node namespace: /arm0", "Endpoint type: PUBLISHER", "GID: 01.0f.ff",
                 "  Reliability: RELIABLE", "  History (Depth): KEEP_LAST (7)", "  Durability: TRANSIENT_LOCAL",
                 "  Lifespan: 2000000000 nanoseconds", "  Deadline: Infinite"]:
        assert line in text.splitlines()


# ------------------------------------------------------------------------------------------ commands vs a talker


def _start(argv: list[str], env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen(argv, env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=3)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=3)


def _talker(env: dict[str, str], ns: str, *extra: str) -> subprocess.Popen:
    return _start([sys.executable, str(FIXTURES / "chatter.py"), "talk", "--rate", "20", *extra,
                   "--ros-args", "-r", f"__ns:={ns}"], env)


def _cli_all(env: dict[str, str], *commands: list[str], timeout: float = 25.0) -> list[subprocess.CompletedProcess]:
    """Runs several `kuka_rl ...` commands at once (they overlap their discovery waits)."""
    procs = [_start([sys.executable, "-m", "kuka_rl.cli", *argv], env) for argv in commands]
    results = []
    try:
        for argv, proc in zip(commands, procs, strict=True):
            out, err = proc.communicate(timeout=timeout)
            results.append(subprocess.CompletedProcess(argv, proc.returncode, out, err))
    finally:
        for proc in procs:
            _stop(proc)
    return results


NS = f"/kfx{os.getpid()}"


def test_list_info_and_node_list_against_the_talker():
    env = ros_env()
    talker = _talker(env, NS)
    listener = _start([sys.executable, str(FIXTURES / "chatter.py"), "listen", "--topic", f"{NS}/joint_states"], env)
    try:
        # each listing is what discovery found by then, and on a loaded machine the talker or the listener may
        # still be starting (the topic exists once either is up): ask again until both are seen, up to a deadline
        deadline = time.monotonic() + 120
        while True:
            (info,) = _cli_all(env, ["topic", "info", f"{NS}/joint_states", "-v"])
            if ("Publisher count: 1" in info.stdout and "Subscription count: 1" in info.stdout
                    or time.monotonic() > deadline):
                break
        while True:
            listing, nodes = _cli_all(env, ["topic", "list", "-t"], ["node", "list"])
            if (f"{NS}/joint_states" in listing.stdout and f"{NS}/fixture_talker" in nodes.stdout
                    or time.monotonic() > deadline):
                break
    finally:
        _stop(talker)
        _stop(listener)
    assert info.returncode == 0, info.stderr
    assert "Type: sensor_msgs/msg/JointState" in info.stdout and "Publisher count: 1" in info.stdout
    assert "Node name: fixture_talker" in info.stdout and f"Node namespace: {NS}" in info.stdout
    assert "Subscription count: 1" in info.stdout and "Node name: fixture_listener" in info.stdout
    assert "Endpoint type: PUBLISHER" in info.stdout and "Reliability: RELIABLE" in info.stdout
    assert listing.returncode == 0, listing.stderr
    assert f"{NS}/joint_states [sensor_msgs/msg/JointState]" in listing.stdout.splitlines()
    assert nodes.returncode == 0, nodes.stderr
    assert f"{NS}/fixture_talker" in nodes.stdout.splitlines()
    assert not any(line.startswith("/_") for line in nodes.stdout.splitlines())  # the tools' own nodes are hidden


def test_echo_once_prints_fields_and_replays_latched_topics():
    env = ros_env()
    talker = _talker(env, NS, "--latched", "status")
    try:
        joint, latched = _cli_all(env, ["topic", "echo", f"{NS}/joint_states", "--once", "--truncate-length", "8"],
                                  ["topic", "echo", f"{NS}/status", "--once", "--timeout", "10"])
    finally:
        _stop(talker)
    assert joint.returncode == 0, joint.stderr
    lines = joint.stdout.splitlines()
    assert lines[0] == "header:" and "  frame_id: base" in lines and lines[-1] == "---"
    assert "name: [joint_1, joint_2, joint_3, joint_4, joint_5, joint_6, joint_7]" in lines
    assert "velocity: [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, ...]  # 300 items, 8 shown" in lines
    assert re.search(r"^    sec: \d+$", joint.stdout, re.M)
    # published once, before the echo subscribed: only a transient_local subscription gets it
    assert latched.returncode == 0, latched.stderr
    assert latched.stdout.splitlines() == ["data: latched hello", "---"]


def test_hz_reports_the_published_rate():
    env = ros_env()
    talker = _talker(env, NS)
    try:
        (hz,) = _cli_all(env, ["topic", "hz", f"{NS}/joint_states", "--duration", "2"])
    finally:
        _stop(talker)
    assert hz.returncode == 0, hz.stderr
    rates = [float(r) for r in re.findall(r"average rate: ([\d.]+)", hz.stdout)]
    assert rates and 12.0 < rates[-1] < 28.0, hz.stdout  # published at 20 Hz; loose for a loaded machine
    assert re.search(r"min: [\d.]+s max: [\d.]+s std dev: [\d.]+s window: \d+", hz.stdout)


def test_missing_topic_is_a_clear_error():
    env = ros_env()
    results = _cli_all(env, ["topic", "echo", "/no_such_topic", "--wait", "0.5"],
                       ["topic", "hz", "/no_such_topic", "--wait", "0.5"],
                       ["topic", "info", "/no_such_topic", "--wait", "0.5"])
    for result in results:
        assert result.returncode == 1, result
        assert "'/no_such_topic' does not appear on the graph" in result.stderr
        assert "Traceback" not in result.stderr


def test_echo_timeout_without_messages_and_bad_type_exit_1():
    env = ros_env()
    silent, bad = _cli_all(env, ["topic", "echo", "/silent", "std_msgs/msg/String", "--timeout", "0.5",
                                 "--wait", "0.2"],
                           ["topic", "echo", "/silent", "std_msgs/msg/Nope", "--wait", "0.2"])
    assert silent.returncode == 1 and "no message received on '/silent' within 0.5 s" in silent.stderr
    assert bad.returncode == 1 and "no message type 'Nope'" in bad.stderr


def test_cli_parser_does_not_load_ros():
    code = ("import sys; from kuka_rl.cli import build_parser; build_parser().parse_args(['demo']); "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'std_msgs', 'sensor_msgs')))")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30, cwd=REPO)
    assert result.returncode == 0 and result.stdout.strip() == "[]", result
