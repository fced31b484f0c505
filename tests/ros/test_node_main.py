"""kuka_rl.ros.node_main: a node whose teardown hangs after its work is done still exits, with its own code,
and says where it hung; a signal ends the spin between callbacks, never inside one; a command line rclpy
would ignore or choke on is one line and exit 2."""

import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.ros.graph import REPO, new_domain_id, ros_env

HANGING = Path(__file__).resolve().parent / "fixtures" / "hanging_teardown.py"


def test_a_hung_teardown_exits_with_the_nodes_code_after_the_grace_and_prints_the_stacks():
    start = time.monotonic()
    proc = subprocess.run([sys.executable, str(HANGING), "1.0"], env=ros_env(new_domain_id()), cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    took = time.monotonic() - start
    assert proc.returncode == 3, proc.stdout + proc.stderr
    assert "destroying" in proc.stdout and took < 30
    assert "hanging_teardown: teardown took over 1 s; exiting with 3" in proc.stderr
    assert "in destroy_node" in proc.stderr  # the hung frame, from faulthandler


SLOW = Path(__file__).resolve().parent / "fixtures" / "slow_callback.py"


def _signal_inside_the_callback(tmp_path: Path, signals: list[int]) -> tuple[int, list[str]]:
    """Starts the slow-callback node, sends ``signals`` once its callback runs, then releases the callback."""
    release = tmp_path / "release"
    proc = subprocess.Popen([sys.executable, "-u", str(SLOW), str(release)], env=ros_env(new_domain_id()),
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: queue.Queue[str] = queue.Queue()
    reader = threading.Thread(target=lambda: [lines.put(line.rstrip()) for line in proc.stdout], daemon=True)
    reader.start()
    try:
        seen = []
        while "callback started" not in seen:
            seen.append(lines.get(timeout=60))
        for sig in signals:
            proc.send_signal(sig)
            time.sleep(0.5)  # (the handler runs before the callback's next bytecode; this only spaces the two)
        release.touch()
        code = proc.wait(timeout=60)
    finally:
        proc.kill()
    reader.join(timeout=10)  # to the end of its output
    while not lines.empty():
        seen.append(lines.get())
    return code, seen


@pytest.mark.parametrize("stop_signal", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_inside_a_callback_lets_it_finish_and_then_stops_the_spin(tmp_path, stop_signal):
    """Ctrl-C used to raise KeyboardInterrupt inside whatever callback ran: a learner halfway through storing
    an episode then checkpointed the torn state (its counter raised, its progress row not written)."""
    code, lines = _signal_inside_the_callback(tmp_path, [stop_signal])
    assert code == 0, lines
    assert lines.count("callback started") == 1, lines  # no callback after the signal
    assert lines.index("callback finished") < lines.index("destroyed"), lines


def test_a_second_signal_stops_at_once_even_inside_a_callback(tmp_path):
    code, lines = _signal_inside_the_callback(tmp_path, [signal.SIGINT, signal.SIGINT])
    assert code == 0, lines
    assert "callback finished" not in lines and "destroyed" in lines, lines


@pytest.mark.parametrize("argv, fragment", [
    (["-p", "seed:=5"], "unexpected argument(s) '-p seed:=5': node parameters go after --ros-args"),
    (["--bogus"], "unexpected argument(s) '--bogus'"),
    (["--ros-args", "-p", "seed"], "invalid --ros-args: Failed to parse ROS arguments: Couldn't parse parameter"),
    (["--ros-args", "--params-file", "/nonexistent.yaml"], "invalid --ros-args"),
])
def test_a_node_command_line_rclpy_would_ignore_or_choke_on_is_one_line_and_exit_2(argv, fragment):
    proc = subprocess.run([sys.executable, "-m", "kuka_rl.cli", "run", "sim_node", *argv], env=ros_env(new_domain_id()),
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert fragment in proc.stderr and "Traceback" not in proc.stderr


def test_a_learner_node_refuses_a_folder_that_holds_a_run_unless_resuming(tmp_path):
    held = tmp_path / "held"
    held.mkdir()
    (held / "progress.csv").write_text("episode,success\n1,1\n")
    proc = subprocess.run([sys.executable, "-m", "kuka_rl.cli", "run", "learner_node", "--ros-args", "-p",
                           f"config:={REPO / 'config' / 'ddpg.yaml'}", "-p", f"out:={held}"],
                          env=ros_env(new_domain_id()), cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "already holds a run (progress.csv); resume it" in proc.stderr
    assert (held / "progress.csv").read_text() == "episode,success\n1,1\n" and not (held / "checkpoint").exists()
