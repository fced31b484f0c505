"""The launcher: prefixed output, respawn, shutdown on the required process's exit and on Ctrl-C with no
process left behind; `kuka_rl launch` / `kuka_rl run` flags. Children are the fixtures in tests/ros/fixtures
(proc.py: a plain process; chatter.py: a real rclpy talker/listener), not the project's nodes."""

from __future__ import annotations

import io
import itertools
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import types
from pathlib import Path

import pytest

from kuka_rl.cli import main as cli_main
from kuka_rl.devtools import launch
from kuka_rl.devtools.supervise import Launcher, ProcessSpec
from tests.processes import alive, wait_dead

FIXTURES = Path(__file__).resolve().parent / "fixtures"
REPO = Path(__file__).resolve().parents[2]
PROC = [sys.executable, str(FIXTURES / "proc.py")]
CHATTER = [sys.executable, str(FIXTURES / "chatter.py")]
_domains = itertools.count(35)  # test_tools.py counts from 0: different ids in one session


def ros_env() -> dict[str, str]:
    domain = 30 + (os.getpid() * 7 + next(_domains)) % 70
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                PYTHONUNBUFFERED="1")


def pids_in(text: str) -> list[int]:
    """Every pid the launcher started and every grandchild a fixture reported."""
    found = re.findall(r"\[launch\] started \S+ \(pid (\d+)\)", text) + re.findall(r"\] grandchild (\d+)$", text, re.M)
    return sorted({int(p) for p in found})


class Watched:
    """A subprocess whose merged output is collected by a thread; ``wait_for`` a regex with a timeout."""

    def __init__(self, argv: list[str], env: dict[str, str] | None = None):
        self.proc = subprocess.Popen(argv, env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, start_new_session=True)
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            with self._cond:
                self.lines.append(line)
                self._cond.notify_all()

    @property
    def text(self) -> str:
        with self._cond:
            return "".join(self.lines)

    def wait_for(self, pattern: str, timeout: float, count: int = 1) -> None:
        deadline = time.monotonic() + timeout
        with self._cond:
            while len(re.findall(pattern, "".join(self.lines), re.M)) < count:
                left = deadline - time.monotonic()
                if left <= 0 or self.proc.poll() is not None and not self._thread.is_alive():
                    raise AssertionError(f"no {pattern!r} x{count} in output:\n{''.join(self.lines)}")
                self._cond.wait(min(left, 0.1))

    def kill(self) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.proc.wait(timeout=5)
        self._thread.join(timeout=2)


def run_launcher_process(specs: list[ProcessSpec], sigint_timeout: float, env: dict[str, str] | None = None):
    payload = json.dumps([{"name": s.name, "argv": s.argv, "respawn": s.respawn, "required": s.required}
                          for s in specs])
    return Watched([sys.executable, str(FIXTURES / "run_launcher.py"), payload, str(sigint_timeout)], env)


# ------------------------------------------------------------------------------------------ in-process


def test_children_output_is_prefixed_and_launch_ends_when_all_exit():
    out = io.StringIO()
    specs = [ProcessSpec("arm0/sim_node", PROC + ["--lines", "3"]),
             ProcessSpec("arm1/actor_node", PROC + ["--lines", "2"])]
    assert Launcher(specs, out=out).run() == 0
    lines = out.getvalue().splitlines()
    for name, n in [("arm0/sim_node", 3), ("arm1/actor_node", 2)]:
        assert [line for line in lines if line.startswith(f"[{name}] line")] == [f"[{name}] line {k}" for k in range(n)]
    assert "[launch] every process has exited" in lines
    assert all(re.match(r"\[(launch|arm0/sim_node|arm1/actor_node)\] ", line) for line in lines)


def test_crashing_child_is_respawned_and_required_exit_stops_everything(tmp_path):
    out = io.StringIO()
    starts = tmp_path / "starts.txt"
    specs = [
        # exits once the sim has run and ended three times, however slowly the machine starts Python
        ProcessSpec("learner_node", PROC + ["--after-starts", str(starts), "3", "--exit", "3"], required=True),
        ProcessSpec("arm0/sim_node", PROC + ["--exit", "1", "--starts", str(starts)], respawn=True,
                    max_restarts=2, respawn_delay=0.05),
        # ignores SIGINT and leaves a grandchild: the shutdown must escalate and clean its group
        ProcessSpec("arm0/actor_node", PROC + ["--sleep", "-1", "--ignore-sigint", "--grandchild"]),
    ]
    start = time.monotonic()
    code = Launcher(specs, out=out, sigint_timeout=0.5, sigterm_timeout=1.0).run()
    text = out.getvalue()
    assert code == 3, text  # the required process's exit code
    assert time.monotonic() - start < 60  # the shutdown escalates instead of waiting on the stubborn actor
    assert len(starts.read_text().split()) == 3, text  # first run + 2 restarts, then it gives up
    assert "[launch] respawning arm0/sim_node in 0.05 s (restart 1/2)" in text
    assert "[launch] respawning arm0/sim_node in 0.1 s (restart 2/2)" in text
    assert "[launch] arm0/sim_node: not respawning, it died 3 times in a row" in text
    assert "[launch] learner_node is required: stopping everything" in text
    assert "[arm0/actor_node] got SIGINT" in text and "arm0/actor_node (pid" in text
    pids = pids_in(text)
    assert len(pids) == 6, text  # 1 + 3 + 1 children, 1 grandchild
    assert wait_dead(pids) == []


def test_a_required_process_that_cannot_start_ends_the_launch():
    out = io.StringIO()
    specs = [ProcessSpec("learner_node", ["/nonexistent/learner"], required=True),
             ProcessSpec("arm0/sim_node", PROC + ["--sleep", "-1"], respawn=True)]
    assert Launcher(specs, out=out, sigint_timeout=2.0).run() == 1
    text = out.getvalue()
    assert "learner_node: cannot start '/nonexistent/learner'" in text
    assert wait_dead(pids_in(text)) == []


# ------------------------------------------------------------------------------------------ launcher processes


def test_ctrl_c_stops_ros_nodes_and_leaves_no_process_behind():
    env = ros_env()
    specs = [
        ProcessSpec("talker", CHATTER + ["talk", "--rate", "50", "--ros-args", "-r", "__ns:=/arm0"]),
        ProcessSpec("listener", CHATTER + ["listen", "--topic", "/arm0/joint_states"], respawn=True),
        ProcessSpec("stubborn", PROC + ["--sleep", "-1", "--ignore-sigint", "--grandchild"], respawn=True),
    ]
    launcher = run_launcher_process(specs, sigint_timeout=2.0, env=env)
    try:
        launcher.wait_for(r"^\[listener\] heard 10$", timeout=20)  # the nodes run and talk over DDS
        launcher.wait_for(r"^\[stubborn\] grandchild \d+$", timeout=5)
        os.kill(launcher.proc.pid, signal.SIGINT)  # what Ctrl-C in its terminal does
        assert launcher.proc.wait(timeout=15) == 130
        launcher.kill()
        text = launcher.text
        assert "[talker] interrupted, shutting down" in text and "[listener] interrupted, shutting down" in text
        assert "[stubborn] got SIGINT" in text and "[launch] sending SIGTERM to stubborn" in text
        assert "respawning" not in text  # deaths during the shutdown are not respawned
        pids = pids_in(text)
        assert len(pids) == 4, text
        assert wait_dead(pids) == [], text
    finally:
        launcher.kill()
        for pid in pids_in(launcher.text):
            if alive(pid):
                os.kill(pid, signal.SIGKILL)


def test_second_ctrl_c_escalates_and_sigterm_stops_the_launch():
    specs = [ProcessSpec("stubborn", PROC + ["--sleep", "-1", "--ignore-sigint"])]
    launcher = run_launcher_process(specs, sigint_timeout=60.0)  # only the second Ctrl-C ends it early
    polite = run_launcher_process([ProcessSpec("polite", PROC + ["--sleep", "-1"])], sigint_timeout=5.0)
    try:
        launcher.wait_for(r"^\[stubborn\] pid \d+$", timeout=10)
        polite.wait_for(r"^\[polite\] pid \d+$", timeout=10)
        os.kill(launcher.proc.pid, signal.SIGINT)
        launcher.wait_for(r"^\[stubborn\] got SIGINT$", timeout=5)
        start = time.monotonic()
        os.kill(launcher.proc.pid, signal.SIGINT)
        assert launcher.proc.wait(timeout=10) == 130 and time.monotonic() - start < 5
        assert "[launch] sending SIGTERM to stubborn" in launcher.text
        os.kill(polite.proc.pid, signal.SIGTERM)
        assert polite.proc.wait(timeout=10) == 128 + signal.SIGTERM
        polite.kill()
        assert "[launch] SIGTERM: stopping everything" in polite.text and "[polite] got SIGINT" in polite.text
        assert wait_dead(pids_in(launcher.text) + pids_in(polite.text)) == []
    finally:
        for watched in (launcher, polite):
            watched.kill()
            for pid in pids_in(watched.text):
                if alive(pid):
                    os.kill(pid, signal.SIGKILL)


def test_children_die_with_a_sigkilled_launcher():
    specs = [ProcessSpec("a", PROC + ["--sleep", "-1"]), ProcessSpec("b", PROC + ["--sleep", "-1", "--ignore-sigint"])]
    launcher = run_launcher_process(specs, sigint_timeout=5.0)
    try:
        launcher.wait_for(r"^\[[ab]\] pid \d+$", timeout=10, count=2)
        pids = pids_in(launcher.text)
        os.kill(launcher.proc.pid, signal.SIGKILL)  # no chance to clean up: PR_SET_PDEATHSIG does it
        launcher.proc.wait(timeout=5)
        assert len(pids) == 2 and wait_dead(pids) == []
    finally:
        launcher.kill()
        for pid in pids_in(launcher.text):
            if alive(pid):
                os.kill(pid, signal.SIGKILL)


# ------------------------------------------------------------------------------------------ the real graph's specs


def test_graph_specs_namespaces_params_and_episodes():
    specs = launch.graph_specs("/tmp/p.yaml", actors=2, episodes=7, python="py", config="/c/m.yaml")
    assert [s.name for s in specs] == ["learner_node", "arm0/sim_node", "arm0/actor_node", "arm1/sim_node",
                                       "arm1/actor_node"]
    learner = specs[0]
    assert learner.required and learner.respawn and learner.final_codes == (0, 2)  # a crash respawns it, resumed
    assert learner.argv == ["py", "-m", "kuka_rl.cli", "run", "learner_node", "--ros-args", "--params-file",
                            "/tmp/p.yaml", "-p", "config:=/c/m.yaml", "-p", "episodes:=7"]
    assert learner.respawn_argv == [*learner.argv, "-p", "resume:=true"]
    assert specs[3].argv[-10:] == ["-r", "__ns:=/arm1", "--params-file", "/tmp/p.yaml", "-p", "config:=/c/m.yaml",
                                   "-p", "seed:=1", "-p", "publish_clock:=false"]  # own episodes; one /clock
    assert all(s.respawn and not s.required for s in specs[1:])
    assert [s.final_codes for s in specs[1:]] == [(), (0,), (), (0,)]  # an actor the learner stopped stays stopped
    assert "-p" not in launch.graph_specs("/tmp/p.yaml", actors=1)[0].argv
    for bad in [{"actors": 0}, {"actors": 1, "episodes": 0}]:
        with pytest.raises(ValueError):
            launch.graph_specs("/tmp/p.yaml", **bad)


def test_namespaced_params_file_reaches_nodes_in_namespaces(tmp_path, monkeypatch):
    """A plain `sim_node:` key does not apply to /arm0/sim_node; the launcher's rewritten copy does,
    and the learner's -p episodes:=E overrides the file."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    domain = int(ros_env()["ROS_DOMAIN_ID"])
    config = tmp_path / "m.yaml"
    config.write_text("sim_node:\n  ros__parameters:\n    num_objects: 3\n"
                      "learner_node:\n  ros__parameters:\n    episodes: 100\n")
    params = launch.namespaced_params_file(config, tmp_path)
    specs = launch.graph_specs(params, actors=1, episodes=7)

    def param(spec: ProcessSpec, node: str, namespace: str, name: str) -> int:
        ros_args = spec.argv[spec.argv.index("--ros-args"):]
        ros_args = [a for a in ros_args if not a.startswith("__ns:=") and a != "-r"]  # namespace given below
        context = Context()
        rclpy.init(args=["x", *ros_args], context=context, domain_id=domain)
        try:
            n = Node(node, namespace=namespace, context=context, start_parameter_services=False,
                     enable_rosout=False)
            try:
                return n.declare_parameter(name, 1).value
            finally:
                n.destroy_node()
        finally:
            rclpy.try_shutdown(context=context)

    assert param(specs[1], "sim_node", "/arm0", "num_objects") == 3
    assert param(specs[0], "learner_node", "/", "episodes") == 7


def test_launch_flags_are_validated(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("learner_node:\n  ros__parameters:\n    no_such_key: 1\n")
    good = str(REPO / "config" / "ddpg.yaml")
    held = tmp_path / "held"
    held.mkdir()
    (held / "progress.csv").write_text("episode\n1\n")
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    cases = [([good, "--actors", "0"], "--actors: expected a positive integer"),
             ([good, "--actors", "65", "--dry-run"], "--actors must be in 1..64"),
             ([good, "--dry-run", "--run-key", str(blocker / "key")], "which is a file"),
             ([good, "--dry-run", "--out", str(held)], "already holds a run (progress.csv); pass --resume"),
             ([good, "--dry-run", "--out", str(tmp_path / "empty"), "--resume"], "--resume: no checkpoint"),
             ([good, "--episodes", "0"], "--episodes: expected a positive integer"),
             ([str(tmp_path / "missing.yaml")], "does not exist"),
             ([str(bad)], "no_such_key")]
    for argv, fragment in cases:
        with pytest.raises(SystemExit) as excinfo:
            cli_main(["launch", *argv])
        assert excinfo.value.code == 2
        assert fragment in capsys.readouterr().err


def test_a_bad_run_key_fails_before_the_scripted_burn_in(tmp_path, capsys):
    loose = tmp_path / "loose.key"
    loose.write_text("x" * 64)
    loose.chmod(0o644)
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as excinfo:  # (the recipe's 5,000 transitions took minutes before the refusal)
        cli_main(["launch", str(REPO / "config" / "recipe.yaml"), "--out", str(out), "--run-key", str(loose)])
    assert excinfo.value.code == 2 and "0644" in capsys.readouterr().err
    assert not (out / "burn_in.safetensors").exists()


def test_launch_dry_run_prints_the_graph(capsys, monkeypatch):
    monkeypatch.chdir(REPO)
    assert cli_main(["launch", "config/ddpg_per_ger.yaml", "--actors", "2", "--episodes", "5", "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 5
    assert lines[0].startswith("learner_node (required): ") and lines[0].endswith("-p episodes:=5")
    assert "run sim_node --ros-args -r __ns:=/arm1 --params-file" in lines[3]
    assert lines[4].startswith("arm1/actor_node (respawn): ")


def test_run_calls_the_node_main_with_ros_args(monkeypatch, capsys):
    seen = {}
    fake = types.ModuleType("fake_node")
    fake.main = lambda: seen.setdefault("argv", list(sys.argv)) and 4
    monkeypatch.setitem(sys.modules, "fake_node", fake)
    monkeypatch.setitem(launch.NODES, "sim_node", "fake_node")
    monkeypatch.setattr(sys, "argv", ["kuka_rl"])
    assert cli_main(["run", "sim_node", "--ros-args", "-r", "__ns:=/arm0"]) == 4
    assert seen["argv"] == ["sim_node", "--ros-args", "-r", "__ns:=/arm0"]
    with pytest.raises(SystemExit) as excinfo:
        cli_main(["run", "bogus_node"])
    assert excinfo.value.code == 2 and "invalid choice: 'bogus_node'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown node"):
        launch.run_node("bogus_node", [])
