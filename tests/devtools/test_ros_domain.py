"""A bad ROS_DOMAIN_ID: the topic, node and bag tools refuse it with launch's one line and exit 2, before rclpy
(whose own failure is a traceback for 'abc' and a bare Fast DDS log line with exit 1 for 300)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from kuka_rl.cli import main as cli_main
from kuka_rl.devtools.ros_domain import MAX_DOMAIN_ID, domain_id

BAD = [("abc", "ROS_DOMAIN_ID must be an integer 0..232, got 'abc'"),
       ("300", "ROS_DOMAIN_ID must be an integer 0..232, got 300")]


def test_domain_id_reads_ros_domain_id_as_launch_does():
    assert domain_id({}) == domain_id({"ROS_DOMAIN_ID": " "}) == 0
    assert domain_id({"ROS_DOMAIN_ID": " 17 "}) == 17 and domain_id({"ROS_DOMAIN_ID": "232"}) == MAX_DOMAIN_ID
    for value, message in [*BAD, ("-1", "got '-1'"), ("1_0", "got '1_0'"), ("+5", r"got '\+5'"), ("233", "got 233")]:
        with pytest.raises(ValueError, match=message):
            domain_id({"ROS_DOMAIN_ID": value})


@pytest.mark.parametrize(("value", "message"), BAD)
def test_the_ros_tools_refuse_a_bad_ros_domain_id_with_exit_2(value, message, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("ROS_DOMAIN_ID", value)
    commands = {
        "topic": ["topic", "list", "--wait", "1"],
        "topic echo": ["topic", "echo", "/chatter", "std_msgs/msg/String", "--wait", "1"],
        "node": ["node", "list", "--wait", "1"],
        "bag": ["bag", "record", "-o", str(tmp_path / "new"), "/chatter:std_msgs/msg/String"],
    }
    for name, argv in commands.items():
        with pytest.raises(SystemExit) as excinfo:
            cli_main(argv)
        assert excinfo.value.code == 2, argv
        assert capsys.readouterr().err == f"kuka_rl {name.split()[0]}: error: {message}\n", argv
    assert not (tmp_path / "new").exists()  # refused before the bag folder was made


def test_the_installed_command_prints_one_line_not_a_traceback():
    env = {**os.environ, "ROS_DOMAIN_ID": "abc"}
    result = subprocess.run([sys.executable, "-m", "kuka_rl.cli", "topic", "list", "--wait", "1"], env=env,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stderr == "kuka_rl topic: error: ROS_DOMAIN_ID must be an integer 0..232, got 'abc'\n"
