"""The topic tools' argument checks, made before any ROS context: a topic name ROS refuses is exit 2 at once
(not a wait for a topic that cannot exist), an explicit message type that does not import exit 1 at once."""

from __future__ import annotations

import pytest

from kuka_rl.cli import main as cli_main
from kuka_rl.devtools import topic_tools as tools


@pytest.fixture
def no_graph(monkeypatch):
    """Fails the test if a command starts its node: the checks must come first."""
    monkeypatch.setenv("ROS_DOMAIN_ID", "92")
    monkeypatch.setattr(tools, "GraphClient", lambda *a: pytest.fail("joined the graph before checking arguments"))


def test_checked_topic_normalizes_good_names_and_refuses_bad_ones_in_one_line():
    assert tools.checked_topic("arm0/joint_states/") == "/arm0/joint_states"
    for bad, reason in [("/bad topic", "must not contain characters other than alphanumerics"),
                        ("/9bad", "must not have a token that starts with a number"),
                        ("/a//b", "must not contain repeated '/'"), ("~/x", "must not contain characters"),
                        ("/" + "a" * 300, "length should not exceed"), ("/", "invalid topic name '/'")]:
        with pytest.raises(tools.TopicNameError, match=reason) as excinfo:
            tools.checked_topic(bad)
        assert "\n" not in str(excinfo.value) and isinstance(excinfo.value, ValueError)


@pytest.mark.parametrize("argv", [["topic", "echo", "/bad topic", "std_msgs/msg/String"],
                                  ["topic", "echo", "/9bad"], ["topic", "hz", "/9bad"], ["topic", "info", "/a//b"]])
def test_topic_tools_refuse_an_invalid_name_with_exit_2_before_discovery(no_graph, capsys, argv):
    with pytest.raises(SystemExit) as excinfo:
        cli_main(argv)
    assert excinfo.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("kuka_rl topic: error: invalid topic name ") and err.count("\n") == 1, err


def test_echo_refuses_an_unknown_type_at_once_with_exit_1(no_graph, capsys):
    assert cli_main(["topic", "echo", "/x", "std_msgs/msg/Nope", "--wait", "30"]) == 1
    assert capsys.readouterr().err == ("kuka_rl topic echo: error: no message type 'Nope' in std_msgs.msg "
                                       "(type 'std_msgs/msg/Nope')\n")
