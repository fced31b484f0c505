"""The supervisor's queue (what `kuka_rl experiment` needs): at most N children at once, per-child log files,
on_exit with follow-up stages, and an interrupt that stops the running children and starts no queued one.
Children are tests/ros/fixtures/proc.py (a plain process) and one-line Python scripts."""

from __future__ import annotations

import io
import os
import re
import signal
import sys
import threading
import time
from pathlib import Path

import pytest

from kuka_rl.devtools.supervise import CANNOT_START, ChildExit, Launcher, ProcessSpec
from tests.processes import wait_dead

PROC = [sys.executable, str(Path(__file__).resolve().parents[1] / "ros" / "fixtures" / "proc.py")]
# appends "<name> start <t>" and "<name> end <t>" (CLOCK_MONOTONIC is one clock for every process) around a sleep
TIMED = ("import sys, time; name, path = sys.argv[1:3]; "
         "open(path, 'a').write(f'{name} start {time.monotonic()}\\n'); time.sleep(0.4); "
         "open(path, 'a').write(f'{name} end {time.monotonic()}\\n'); print('done', name); sys.exit(int(sys.argv[3]))")


def timed(name: str, events: Path, code: int = 0, log_dir: Path | None = None) -> ProcessSpec:
    return ProcessSpec(name, [sys.executable, "-c", TIMED, name, str(events), str(code)],
                       log_file=None if log_dir is None else log_dir / f"{name}.log")


def most_at_once(events: Path) -> int:
    """The largest number of children between their start and end lines at any moment."""
    marks = []
    for line in events.read_text().splitlines():
        _, kind, stamp = line.split()
        marks.append((float(stamp), 1 if kind == "start" else -1))
    running = peak = 0
    for _, step in sorted(marks, key=lambda m: (m[0], m[1])):  # an end before a start at the same instant
        running += step
        peak = max(peak, running)
    return peak


def test_at_most_n_at_once_with_log_files_exit_codes_and_follow_ups(tmp_path):
    events = tmp_path / "events.txt"
    ended: list[ChildExit] = []

    def on_exit(child: ChildExit) -> ProcessSpec | None:
        ended.append(child)
        return timed("a-next", events, log_dir=tmp_path) if child.name == "a" else None

    specs = [timed("a", events, log_dir=tmp_path), timed("b", events, code=3, log_dir=tmp_path),
             timed("c", events, log_dir=tmp_path), timed("d", events, log_dir=tmp_path)]
    out = io.StringIO()
    launcher = Launcher(specs, out=out, max_running=2, on_exit=on_exit)
    assert launcher.run() == 0 and not launcher.interrupted
    assert most_at_once(events) == 2
    assert {c.name: c.code for c in ended} == {"a": 0, "b": 3, "c": 0, "d": 0, "a-next": 0}
    assert not any(c.stopped for c in ended) and all(0.3 < c.seconds < 10 for c in ended)
    starts = {line.split()[0]: float(line.split()[2]) for line in events.read_text().splitlines() if " start " in line}
    ends = {line.split()[0]: float(line.split()[2]) for line in events.read_text().splitlines() if " end " in line}
    assert starts["a-next"] > ends["a"]  # a's next stage waited for a ...
    assert starts["a-next"] < starts["d"]  # ... and took its slot before the queue's next
    log = (tmp_path / "b.log").read_text()
    assert log.startswith("\n$ ") and log.rstrip().endswith("done b")  # the command line, then the output
    assert "[b]" not in out.getvalue() and "[launch] b (pid" in out.getvalue()  # output in the file, not prefixed


def test_a_child_that_cannot_start_is_reported_and_the_rest_run(tmp_path):
    events = tmp_path / "events.txt"
    ended: list[ChildExit] = []
    specs = [ProcessSpec("missing", ["/nonexistent/binary"]), timed("a", events)]
    messages: list[str] = []
    launcher = Launcher(specs, max_running=1, on_exit=lambda c: ended.append(c), messages=messages.append,
                        quiet=True)
    assert launcher.run() == 0
    assert [(c.name, c.code) for c in ended] == [("missing", CANNOT_START), ("a", 0)]
    assert len(messages) == 1  # quiet: only the failure, no started/exited lines
    assert messages[0].startswith("missing: cannot start '/nonexistent/binary': ")


def test_interrupt_stops_the_running_children_and_starts_no_queued_one(tmp_path):
    specs = [ProcessSpec(name, PROC + ["--sleep", "-1", "--ignore-sigint", "--grandchild"],
                         log_file=tmp_path / f"{name}.log") for name in ("a", "b", "c")]
    ended: list[ChildExit] = []
    launcher = Launcher(specs, out=io.StringIO(), max_running=2, on_exit=ended.append, sigint_timeout=0.5,
                        sigterm_timeout=2.0)

    def reported_grandchild(name: str) -> bool:  # the child is running with its SIGINT handler installed
        log = tmp_path / f"{name}.log"
        return log.exists() and re.search(r"^grandchild \d+$", log.read_text(), re.M) is not None

    def interrupt_once_running() -> None:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not (reported_grandchild("a") and reported_grandchild("b")):
            time.sleep(0.05)
        launcher.interrupt()

    thread = threading.Thread(target=interrupt_once_running)
    thread.start()
    start = time.monotonic()
    code = launcher.run()
    thread.join()
    assert code == 130 and launcher.interrupted
    assert time.monotonic() - start < 25
    assert not (tmp_path / "c.log").exists()  # queued, never started
    # SIGINT first (ignored by these children), then SIGTERM, which ends them
    assert sorted((c.name, c.code, c.stopped) for c in ended) == [("a", -signal.SIGTERM, True),
                                                                  ("b", -signal.SIGTERM, True)]
    pids = []
    for name in ("a", "b"):
        text = (tmp_path / f"{name}.log").read_text()
        assert "got SIGINT" in text
        pids += [int(p) for p in re.findall(r"^(?:pid|grandchild) (\d+)$", text, re.M)]
    assert len(pids) == 4
    assert wait_dead(pids) == []  # the grandchildren too: each child's process group is killed


def test_bad_arguments_are_refused():
    with pytest.raises(ValueError, match="max_running must be >= 1"):
        Launcher([ProcessSpec("a", ["true"])], max_running=0)
    with pytest.raises(ValueError, match="'a' is given twice"):
        Launcher([ProcessSpec("a", ["true"]), ProcessSpec("a", ["false"])])


def test_children_after_a_ready_line_start_once_it_is_printed(tmp_path):
    """A recorder must be subscribed before the publishers start: later children wait for its ready line."""
    import sys

    from kuka_rl.devtools.supervise import Launcher, ProcessSpec

    marks = tmp_path / "marks"
    first = ProcessSpec("first", [sys.executable, "-c", f"import time; time.sleep(1.0); "
                                  f"open({str(marks)!r}, 'a').write('first\\n'); print('READY', flush=True); "
                                  "time.sleep(0.5)"], ready_line="READY")
    second = ProcessSpec("second", [sys.executable, "-c", f"open({str(marks)!r}, 'a').write('second\\n')"],
                         required=True)
    assert Launcher([first, second], out=io.StringIO()).run(install_signal_handlers=False) == 0
    assert marks.read_text().split() == ["first", "second"]


def test_a_required_child_that_crashes_is_respawned_with_its_respawn_argv_and_a_final_code_ends_it(tmp_path):
    """The learner's shape: killed -> restarted with respawn_argv (resume:=true); exit 0 -> the launch ends.
    And a respawning child whose exit code is final (an actor told to stop) is not started again."""
    marks = tmp_path / "marks.txt"
    # first start: record argv and die by SIGKILL; the respawn (argv ends with 'resumed'): record and exit 0
    script = ("import os, signal, sys, time; open(sys.argv[1], 'a').write(' '.join(sys.argv[2:]) + '\\n'); "
              "sys.exit(0) if sys.argv[-1] == 'resumed' else os.kill(os.getpid(), signal.SIGKILL)")
    learner = ProcessSpec("learner", [sys.executable, "-c", script, str(marks), "fresh"], required=True,
                          respawn=True, respawn_delay=0.05, final_codes=(0, 2),
                          respawn_argv=[sys.executable, "-c", script, str(marks), "fresh", "resumed"])
    stopper = ProcessSpec("actor", [sys.executable, "-c", f"open({str(marks)!r}, 'a').write('actor\\n')"],
                          respawn=True, respawn_delay=0.05, final_codes=(0,))
    sleeper = ProcessSpec("sim", [*PROC, "--sleep", "30"], respawn=True)
    out = io.StringIO()
    assert Launcher([stopper, sleeper, learner], out=out, sigint_timeout=2.0).run() == 0
    lines = marks.read_text().splitlines()
    assert lines.count("actor") == 1  # exit 0 was final: never respawned
    assert [line for line in lines if line != "actor"] == ["fresh", "fresh resumed"]
    assert "learner (pid" in out.getvalue() and "killed by SIGKILL" in out.getvalue()


def test_a_required_child_that_keeps_dying_ends_the_launch_with_its_code():
    spec = ProcessSpec("learner", [sys.executable, "-c", "import sys; sys.exit(1)"], required=True, respawn=True,
                       respawn_delay=0.01, max_restarts=2, final_codes=(0, 2))
    out = io.StringIO()
    assert Launcher([spec], out=out).run() == 1
    assert "not respawning, it died 3 times in a row: stopping everything" in out.getvalue()


def test_each_child_leads_its_own_process_group_inside_the_launchers_session(tmp_path):
    """A group of its own (one SIGINT reaches what it spawned) but not a session of its own: on Linux each
    session is a scheduler autogroup, so a child in a new session would take a full CPU share of its own
    however `nice` the launcher is."""
    ids = tmp_path / "ids.txt"
    script = (f"import os; open({str(ids)!r}, 'w').write(' '.join(map(str, (os.getpid(), os.getpgid(0), "
              "os.getsid(0), os.nice(0)))))")
    launcher = Launcher([ProcessSpec("ids", [sys.executable, "-c", script])], out=io.StringIO())
    assert launcher.run() == 0
    pid, pgid, sid, nice = map(int, ids.read_text().split())
    assert pgid == pid != os.getpgid(0)
    assert sid == os.getsid(0)
    assert nice == os.nice(0)
