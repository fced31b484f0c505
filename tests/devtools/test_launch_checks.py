"""`kuka_rl launch` before any node starts: a bad --out fails with exit 2 and starts no child; stale temp files
of the run directory are removed; --record adds the bag recorder, started first, in the learner's environment."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from kuka_rl.cli import main as cli_main
from kuka_rl.devtools import launch

REPO = Path(__file__).resolve().parents[2]
CONFIG = str(REPO / "config" / "ddpg.yaml")


@pytest.fixture
def started(monkeypatch) -> list:
    """The specs a Launcher was asked to run (none is started for real)."""
    runs: list = []

    class FakeLauncher:
        def __init__(self, specs, **kwargs):
            runs.append(specs)

        def run(self) -> int:
            return 0

    monkeypatch.setattr(launch, "Launcher", FakeLauncher)
    return runs


def _fails(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as excinfo:
        cli_main(["launch", CONFIG, *argv])
    assert excinfo.value.code == 2
    return capsys.readouterr().err


def test_a_bad_out_fails_before_any_child_starts(tmp_path, capsys, started):
    a_file = tmp_path / "file"
    a_file.write_text("x")
    assert "is a file, not a directory" in _fails(["--out", str(a_file)], capsys)
    assert "which is a file" in _fails(["--out", str(a_file / "run")], capsys)
    if Path("/sys").is_dir():  # not writable even for root
        assert "cannot be written" in _fails(["--out", "/sys/kuka_rl_run"], capsys)
    if os.geteuid() != 0:
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        assert "cannot be written" in _fails(["--out", str(locked / "run")], capsys)
        assert "is not writable" in _fails(["--out", str(locked / "run"), "--dry-run"], capsys)
    assert started == []
    assert cli_main(["launch", CONFIG, "--out", str(tmp_path / "new" / "run")]) == 0
    assert (tmp_path / "new" / "run").is_dir() and len(started) == 1


def test_launch_removes_stale_temp_files_of_the_run(tmp_path, started):
    run = tmp_path / "run"
    (run / "checkpoint").mkdir(parents=True)
    stale = [run / ".summary.json.999999999.abcdefgh.tmp",
             run / "checkpoint" / ".replay-000000010-1.safetensors.999999999.abcdefgh.tmp"]
    for path in stale:
        path.write_bytes(b"left by a learner killed while saving")
    assert cli_main(["launch", CONFIG, "--out", str(run), "--dry-run", "--resume"]) == 0
    assert all(p.exists() for p in stale)  # a dry run changes nothing
    assert cli_main(["launch", CONFIG, "--out", str(run), "--resume"]) == 0  # the relaunch after the kill
    assert not any(p.exists() for p in stale)


def test_record_adds_the_recorder_first_with_every_arm_topic(tmp_path, capsys, started):
    run = tmp_path / "run"
    assert cli_main(["launch", CONFIG, "--actors", "2", "--out", str(run), "--record"]) == 0
    specs = started[0]
    recorder = specs[0]
    assert recorder.name == "bag_recorder" and not recorder.respawn and not recorder.required
    assert recorder.env == specs[1].env  # the learner's environment (its domain)
    args = recorder.argv[recorder.argv.index("record") + 1:]
    assert args[:2] == ["-o", str(run / "bag")]
    topics = dict(a.split(":", 1) for a in args[2:])
    assert topics["/episodes"] == "std_msgs/msg/Float32MultiArray"
    assert topics["/learner/metrics"] == "diagnostic_msgs/msg/DiagnosticArray"
    for k in range(2):
        assert topics[f"/arm{k}/ee_cmd"] == "geometry_msgs/msg/TwistStamped"
        assert topics[f"/arm{k}/joint_states"] == "sensor_msgs/msg/JointState"
    assert "/policy_weights" not in topics and "/clock" not in topics
    assert [s.name for s in specs[1:]] == [s.name for s in launch.graph_specs("p.yaml", actors=2)]

    (run / "bag").mkdir()
    (run / "bag" / "metadata.yaml").write_text("x")
    assert "already holds a bag" in _fails(["--out", str(run), "--record"], capsys)
    assert len(started) == 1


def test_dry_run_with_record_prints_the_recorder(tmp_path, capsys):
    assert cli_main(["launch", CONFIG, "--out", str(tmp_path / "run"), "--record", "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("bag_recorder: ") and f"bag record -o {tmp_path / 'run' / 'bag'} /episodes:" in lines[0]
    assert lines[1].startswith("learner_node (required): ")
    assert not (tmp_path / "run").exists()  # a dry run creates nothing
