"""The CLI: demo runs and reports, bad flags fail with a clear message."""

import importlib
import os
from pathlib import Path

import pytest

from kuka_rl.cli import main
from kuka_rl.config import CONFIG_DIR, load_config
from kuka_rl.training.common import load_burn_in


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


def test_more_objects_than_the_tray_takes_is_refused_before_any_episode(capsys):
    with pytest.raises(SystemExit) as excinfo:  # (60 ran for minutes: each object is dropped and settled)
        main(["demo", "--episodes", "1", "--num-objects", "60"])
    assert excinfo.value.code == 2
    assert "num_objects must be an integer in 1..16, got 60" in capsys.readouterr().err


def test_the_shipped_policy_exports_under_its_name(tmp_path, capsys):
    assert main(["export", "--checkpoint", "shipped", "--out", str(tmp_path / "again")]) == 0
    assert (tmp_path / "again.json").is_file() and (tmp_path / "again.safetensors").is_file()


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


def _refuse(*_args, **_kwargs):
    raise AssertionError("an episode ran before the options were checked")


TD3 = str(CONFIG_DIR / "td3.yaml")
#: the module, not the ``evaluate`` function that ``kuka_rl.training`` exports under the same name
evaluate_module = importlib.import_module("kuka_rl.training.evaluate")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["evaluate", "--checkpoint", "shipped", "--episodes", "1", "--json", "{tmp}"],
         "--json '{tmp}' is a directory"),
        (["evaluate", "--checkpoint", "shipped", "--episodes", "1", "--json", "{tmp}/a_file/new/r.json"],
         "--json '{tmp}/a_file/new/r.json': '{tmp}/a_file' is not a folder"),
        (["burn-in", "--checkpoint", "shipped", "--transitions", "20", "--out", "{tmp}"],
         "--out '{tmp}' is a directory"),
        (["burn-in", "--scripted", "--config", TD3, "--transitions", "20", "--out", "{tmp}/locked/b.safetensors"],
         "folder '{tmp}/locked' is not writable"),
        (["burn-in", "--scripted", "--config", TD3, "--explore", "--out", "{tmp}/b.safetensors"],
         "--explore adds a trained agent's exploration noise"),
        (["plot", "{tmp}", "--figures", ",", "--out", "{tmp}/plots"], "--figures ',' names no figure"),
    ],
)
def test_outputs_and_options_that_cannot_work_fail_before_any_episode(argv, message, tmp_path, monkeypatch, capsys):
    (tmp_path / "a_file").write_bytes(b"")
    (tmp_path / "locked").mkdir()
    real_access = os.access  # tests run as root, where a chmod-ed folder stays writable
    monkeypatch.setattr(os, "access", lambda path, mode: Path(path) != tmp_path / "locked" and real_access(path, mode))
    monkeypatch.setattr(evaluate_module, "load_acting_policy", _refuse)
    monkeypatch.setattr(evaluate_module, "make_env", _refuse)
    with pytest.raises(SystemExit) as exc:
        main([arg.replace("{tmp}", str(tmp_path)) for arg in argv])
    assert exc.value.code == 2 and message.replace("{tmp}", str(tmp_path)) in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "locked"]


def test_a_scripted_burn_in_collects_in_the_physics_asked_for(tmp_path, capsys):
    own = load_config(TD3).sim.physics
    other = "fast" if own != "fast" else "exact"
    for name, flags in ((own, []), (other, ["--physics", other])):
        out = tmp_path / f"{name}.safetensors"
        assert main(["burn-in", "--scripted", "--config", TD3, "--transitions", "10", "--out", str(out), *flags]) == 0
        assert load_burn_in(out)[1]["physics"] == name
