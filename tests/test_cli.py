"""The CLI: demo runs and reports, bad flags fail with a clear message."""

import pytest

from kuka_rl.cli import main
from kuka_rl.config import CONFIG_DIR


def test_demo_prints_success_rates(capsys):
    assert main(["demo", "--episodes", "2"]) == 0
    out = capsys.readouterr().out
    assert "scripted policy: success" in out and "random policy: success" in out


def test_demo_footprint_turns_the_gripper_and_grasps_more(capsys):
    def scripted_success(*flags):
        assert main(["demo", "--episodes", "10", *flags]) == 0
        line = next(x for x in capsys.readouterr().out.splitlines() if "scripted policy" in x)
        return float(line.split("success ")[1].split()[0])

    # the same 10 exact-physics scenes: turning square to the footprint grasps one that centring alone drops
    assert scripted_success("--footprint") > scripted_success()


@pytest.mark.parametrize("argv", [["demo", "--episodes", "0"], ["demo", "--episodes", "x"], ["fly"]])
def test_bad_flags_exit_with_usage_error(argv, capsys):
    with pytest.raises(SystemExit) as excinfo:
        main(argv)
    assert excinfo.value.code == 2
    assert "error" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["train", "--config", "config/recipe.yaml", "--config", "config/td3.yaml"],
                                  ["demo", "--episodes", "2", "--episodes", "3"]])
def test_an_option_given_twice_is_an_error_not_the_last_value(argv, capsys):
    with pytest.raises(SystemExit) as excinfo:
        main(argv)
    assert excinfo.value.code == 2
    assert f"{argv[-2]} given twice" in capsys.readouterr().err


def test_a_set_value_that_is_not_yaml_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as excinfo:  # (was a yaml.ParserError traceback)
        main(["train", "--config", str(CONFIG_DIR / "recipe.yaml"), "--out", str(tmp_path / "run"), "--set", "a=[1,"])
    assert excinfo.value.code == 2
    err = capsys.readouterr().err
    assert "--set 'a=[1,' is not valid YAML" in err and "Traceback" not in err
    assert not (tmp_path / "run").exists()


def test_bad_object_set_is_a_clear_error(capsys):
    with pytest.raises(SystemExit) as excinfo:
        main(["demo", "--episodes", "1", "--objects", "everything"])
    assert excinfo.value.code == 2
    assert "unknown object set" in capsys.readouterr().err


def test_node_entry_points_start_and_reject_bad_parameters(monkeypatch, capsys):
    """The console scripts of setup.py are the nodes' mains; bad parameters exit 2 naming the problem.

    In-process (no child processes): each main fails while validating its parameters, before it
    builds a world or talks to anyone; a private domain keeps even that off the network.
    """
    import re
    from pathlib import Path

    from actor_node.actor_node import main as actor_main
    from learner_node.learner_node import main as learner_main
    from sim_node.sim_node import main as sim_main
    from tests.ros.graph import new_domain_id

    monkeypatch.setenv("ROS_DOMAIN_ID", str(new_domain_id()))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    setup = (Path(__file__).resolve().parents[1] / "setup.py").read_text()
    for node in ("sim_node", "actor_node", "learner_node"):
        assert re.search(rf'"{node} = {node}\.{node}:main"', setup)
    config = Path(__file__).resolve().parents[1] / "config" / "ddpg.yaml"
    for main_fn, params, needle in (
            (sim_main, ["objects:=everything"], "sim_node.objects"),
            (actor_main, [f"config:={config}", "sim_timeout_s:=-1.0"], "actor_node.sim_timeout_s"),
            (actor_main, [], "parameter 'config' is required"),
            (learner_main, ["config:=/nonexistent.yaml"], "/nonexistent.yaml")):
        args = [a for p in params for a in ("-p", p)]
        assert main_fn(["node", "--ros-args", *args]) == 2
        err = capsys.readouterr().err
        assert "invalid parameters" in err and needle in err
