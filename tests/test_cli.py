"""The CLI: demo runs and reports, bad flags fail with a clear message."""

import pytest

from kuka_rl.cli import main


def test_demo_prints_success_rates(capsys):
    assert main(["demo", "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "scripted policy: success" in out and "random policy: success" in out


@pytest.mark.parametrize("argv", [["demo", "--episodes", "0"], ["demo", "--episodes", "x"], ["fly"]])
def test_bad_flags_exit_with_usage_error(argv, capsys):
    with pytest.raises(SystemExit) as excinfo:
        main(argv)
    assert excinfo.value.code == 2
    assert "error" in capsys.readouterr().err


def test_bad_object_set_is_a_clear_error(capsys):
    with pytest.raises(SystemExit) as excinfo:
        main(["demo", "--episodes", "1", "--objects", "everything"])
    assert excinfo.value.code == 2
    assert "unknown object set" in capsys.readouterr().err


def test_node_entry_points_say_they_are_not_built_yet(capsys):
    from sim_node.sim_node import main as sim_main

    assert sim_main() == 1
    assert "not implemented yet" in capsys.readouterr().err
