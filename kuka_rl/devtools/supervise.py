"""Process supervision: what `ros2 launch` does with processes (launch is not installable here), shared by
``kuka_rl launch`` (the node graph) and ``kuka_rl experiment`` (a queue of training runs).

``Launcher(specs).run()`` starts every ``ProcessSpec`` as a child process (at most ``max_running`` at a
time, the others waiting in order) and then:

- prefixes each line a child writes (stdout and stderr) with its name: ``[arm0/sim_node] ...``, or, for a
  spec with a ``log_file``, appends them to that file after a ``$ <argv>`` line;
- calls ``on_exit`` with a ``ChildExit`` on every child's exit; a spec it returns is started in the slot
  the child leaves (a child's next stage: experiment's evaluations after its training);
- respawns a child marked ``respawn`` when it dies, at most ``max_restarts`` times in a row, waiting
  ``respawn_delay`` seconds, doubling up to ``MAX_BACKOFF_S`` (a child that ran ``STABLE_S`` seconds
  starts a new series), with ``respawn_argv`` when given (a learner restarts with resume:=true); an exit
  code in ``final_codes`` is not a death but the end of its work: no respawn (an actor whose learner
  has its episodes exits 0); every death and restart is logged as ``[launch] ...``;
- restarts a child's whole ``group`` when the child exits with one of its ``restart_group_on`` codes: the
  other live members get SIGINT (SIGKILL after ``sigint_timeout``) and respawn as after any death (the
  node graph: an actor that reports its sim/actor pair stalled takes its sim with it);
- ends the launch when a ``required`` child exits for good (the learner once its episode budget is spent;
  a required child with ``respawn`` is respawned unless its code is in ``final_codes``) and returns that
  child's exit code; also when every child has exited for good and none is waiting;
- on Ctrl-C (SIGINT) or SIGTERM: SIGINT to every child, ``sigint_timeout`` to exit (the nodes' shutdown
  idiom), then SIGTERM, ``sigterm_timeout``, then SIGKILL. A second Ctrl-C escalates at once. Returns 130
  (128 + the signal: 143 for SIGTERM).

No orphans: each child runs in its own process group (so one SIGINT reaches it and whatever it spawned,
and the terminal's Ctrl-C reaches only the launcher, which forwards it once) inside the launcher's session
(so `nice kuka_rl ...` lowers the children as well, also against other sessions), and is started with
``PR_SET_PDEATHSIG`` = SIGKILL on Linux, so even a SIGKILLed launcher takes its children with it.
When a child exits, its process group is killed, so no grandchild outlives it either.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

MAX_BACKOFF_S = 30.0
STABLE_S = 30.0
CANNOT_START = 127  # the exit code ``on_exit`` sees for a child that could not be started (as a shell says)


@dataclasses.dataclass
class ProcessSpec:
    """One child process: ``argv`` is run as is (no shell); ``env`` entries are added to the launcher's."""

    name: str
    argv: list[str]
    respawn: bool = False
    env: dict[str, str] | None = None
    required: bool = False  # when it exits, the whole launch ends (ros2 launch's on_exit=Shutdown)
    max_restarts: int = 5
    respawn_delay: float = 1.0  # seconds before the first restart; doubles per consecutive restart
    cwd: str | None = None
    log_file: str | Path | None = None  # its output is appended here instead of prefixed on the launcher's out
    group: str = ""  # children restarted together (a sim/actor pair)
    restart_group_on: tuple[int, ...] = ()  # exit codes of this child that restart the rest of its group
    #: the children queued after this one start only once it prints a line containing this (a recorder that
    #: must be subscribed before anyone publishes), or after ``ready_timeout_s`` / its exit, whichever first
    ready_line: str = ""
    ready_timeout_s: float = 60.0
    respawn_argv: list[str] | None = None  # the argv of a respawn (default: argv)
    final_codes: tuple[int, ...] = ()  # exit codes that end this child's work: never respawned


@dataclasses.dataclass(frozen=True)
class ChildExit:
    """What ``on_exit`` learns of one child process's end."""

    name: str
    code: int  # exit code; -N: killed by signal N; CANNOT_START: never ran
    seconds: float  # wall-clock seconds it ran
    stopped: bool  # it ended while the launcher was stopping everything (after an interrupt or a required exit)


def _child_preexec():
    """The preexec_fn of every child: its own process group (``setpgid``, not a new session: the child stays in
    the launcher's session, so ``nice`` on the launcher and Linux's per-session autogroup scheduling rank the
    whole graph together, where a new session would give each child a full share of the CPU of its own), and
    on Linux ``PR_SET_PDEATHSIG`` = SIGKILL, so a dead launcher takes its children with it."""
    prctl = None
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            prctl = ctypes.CDLL(None, use_errno=True).prctl  # resolved here, in the parent
        except (OSError, AttributeError):
            pass  # no PDEATHSIG; the process group still holds
    parent = os.getpid()

    def preexec() -> None:
        os.setpgid(0, 0)
        if prctl is not None:
            prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
            if os.getppid() != parent:  # the launcher died between fork and prctl
                os._exit(1)

    return preexec


@dataclasses.dataclass
class _Child:
    spec: ProcessSpec
    proc: subprocess.Popen | None = None
    started_at: float = 0.0
    restarts: int = 0  # consecutive restarts in the current series
    starts: int = 0  # times it was started (a respawn is start 2, 3, ...)
    next_start: float | None = None  # pending respawn time
    kill_at: float | None = None  # asked to stop for its group's restart: SIGKILL if still alive then
    reader: threading.Thread | None = None
    done: bool = False  # exited for good
    ready: threading.Event = dataclasses.field(default_factory=threading.Event)  # printed spec.ready_line


def _describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with code {code}"


class Launcher:
    """Runs ``ProcessSpec`` children until a required one exits, all have exited, or it is interrupted.

    ``max_running``: at most this many children at once (a respawning child holds its slot), the rest start
    in order as slots free up; ``on_exit``: called from ``run()``'s thread on every exit, may return the spec
    to start next in the freed slot (only for a child that is done for good, and not while stopping);
    ``messages``: receives the launcher's own messages (default: ``[launch] ...`` lines on ``out``);
    ``quiet``: leave out the routine ones (started, exited, all done), keep failures and the shutdown.
    """

    def __init__(self, specs: list[ProcessSpec], out: TextIO | None = None, sigint_timeout: float = 5.0,
                 sigterm_timeout: float = 3.0, poll: float = 0.05, stable_s: float = STABLE_S,
                 max_backoff: float = MAX_BACKOFF_S, max_running: int | None = None,
                 on_exit: Callable[[ChildExit], ProcessSpec | None] | None = None,
                 messages: Callable[[str], None] | None = None, quiet: bool = False):
        if not specs:
            raise ValueError("nothing to launch")
        if max_running is not None and max_running < 1:
            raise ValueError(f"max_running must be >= 1, got {max_running}")
        self.children: list[_Child] = []
        self._queue: deque[ProcessSpec] = deque()
        self._names: set[str] = set()
        for spec in specs:
            self._enqueue(spec)
        self.max_running, self.on_exit = max_running, on_exit
        self.out = out if out is not None else sys.stdout
        self._messages, self._quiet = messages, quiet
        self.sigint_timeout, self.sigterm_timeout = sigint_timeout, sigterm_timeout
        self.poll, self.stable_s, self.max_backoff = poll, stable_s, max_backoff
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._interrupts = 0  # Ctrl-C / SIGTERM / SIGHUP count
        self._first_signal = signal.SIGINT
        self._start_failed = False  # a required process could not be started
        self._preexec = _child_preexec()

    @property
    def interrupted(self) -> bool:
        """True once Ctrl-C / SIGTERM / SIGHUP (or ``interrupt()``) began the shutdown."""
        return self._interrupts > 0

    # ---- output

    def log(self, text: str, routine: bool = False) -> None:
        if routine and self._quiet:
            return
        if self._messages is not None:
            self._messages(text)
        else:
            self._write(f"[launch] {text}\n")

    def _write(self, text: str) -> None:
        with self._lock:
            try:
                self.out.write(text)
                self.out.flush()
            except (ValueError, OSError):  # output closed (e.g. a closed pipe): keep managing the children
                pass

    def _pump(self, child: _Child, stream: Any) -> None:
        prefix, ready_line = f"[{child.spec.name}] ", child.spec.ready_line
        for raw in iter(stream.readline, b""):
            line = raw.decode("utf-8", errors="replace").rstrip("\r\n")
            self._write(prefix + line + "\n")
            if ready_line and ready_line in line:
                child.ready.set()
        stream.close()

    # ---- processes

    def _enqueue(self, spec: ProcessSpec, first: bool = False) -> None:
        if spec.name in self._names:
            raise ValueError(f"process names must be unique: {spec.name!r} is given twice")
        self._names.add(spec.name)
        if first:
            self._queue.appendleft(spec)
        else:
            self._queue.append(spec)

    def _fill_slots(self) -> None:
        """Starts waiting specs while fewer than ``max_running`` children hold a slot."""
        while self._queue and (self.max_running is None
                               or sum(not c.done for c in self.children) < self.max_running):
            child = _Child(self._queue.popleft())
            self.children.append(child)
            self._start(child)
            if child.spec.ready_line:
                self._wait_ready(child)

    def _wait_ready(self, child: _Child) -> None:
        deadline = time.monotonic() + child.spec.ready_timeout_s
        while not child.ready.wait(0.05):
            if child.proc is None or child.proc.poll() is not None or self._interrupts:
                return
            if time.monotonic() > deadline:
                self.log(f"{child.spec.name} did not print {child.spec.ready_line!r} within "
                         f"{child.spec.ready_timeout_s:g} s: starting the others anyway")
                return

    def _popen(self, spec: ProcessSpec, env: dict[str, str], argv: list[str]) -> subprocess.Popen:
        options = dict(stdin=subprocess.DEVNULL, stderr=subprocess.STDOUT, env=env, cwd=spec.cwd,
                       preexec_fn=self._preexec)
        if spec.log_file is None:
            return subprocess.Popen(argv, stdout=subprocess.PIPE, **options)
        path = Path(spec.log_file)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("a") as log:  # the child keeps its own copy of the descriptor
            log.write(f"\n$ {' '.join(argv)}\n")
            log.flush()
            return subprocess.Popen(argv, stdout=log, **options)

    def _start(self, child: _Child) -> None:
        spec = child.spec
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")  # children's lines arrive as they are written
        env.update(spec.env or {})
        try:
            respawned = child.starts > 0 and spec.respawn_argv is not None
            child.starts += 1
            proc = self._popen(spec, env, spec.respawn_argv if respawned else spec.argv)
        except OSError as error:
            self.log(f"{spec.name}: cannot start {spec.argv[0]!r}: {error}")
            child.proc, child.done = None, True
            if spec.required:
                self._start_failed = True
            self._notify(child, CANNOT_START, 0.0, stopped=False)
            return
        child.proc, child.started_at, child.next_start = proc, time.monotonic(), None
        if proc.stdout is not None:
            child.reader = threading.Thread(target=self._pump, args=(child, proc.stdout), daemon=True)
            child.reader.start()
        self.log(f"started {spec.name} (pid {proc.pid})", routine=True)

    def _notify(self, child: _Child, code: int, seconds: float, stopped: bool) -> None:
        """Tells ``on_exit``; queues the spec it returns first, for the slot this child leaves."""
        if self.on_exit is None:
            return
        follow_up = self.on_exit(ChildExit(child.spec.name, code, seconds, stopped))
        if follow_up is not None and child.done and not stopped:  # (a required exit's shutdown drops it)
            self._enqueue(follow_up, first=True)

    def _on_exit(self, child: _Child, code: int, stopping: bool) -> int | None:
        """Handles one child's death; returns an exit code when the launch should end."""
        self.log(f"{child.spec.name} (pid {child.proc.pid}) {_describe_exit(code)}", routine=True)
        # the preexec made the child the leader of group <pid>: what it spawned and left behind
        # is still in that group; kill it now, while the id cannot have been reused
        self._kill_group(child.proc.pid, signal.SIGKILL)
        child.proc, child.kill_at = None, None
        if not stopping and child.spec.group and code in child.spec.restart_group_on:
            self._restart_group(child, code)
        result = self._after_exit(child, code, stopping)
        self._notify(child, code, time.monotonic() - child.started_at, stopped=stopping)
        return result

    def _after_exit(self, child: _Child, code: int, stopping: bool) -> int | None:
        """Done for good, or a respawn scheduled; an exit code when the launch should end."""
        spec, now = child.spec, time.monotonic()
        if stopping:
            child.done = True
            return None
        final = not spec.respawn or code in spec.final_codes
        if spec.required and final:
            child.done = True
            self.log(f"{spec.name} is required: stopping everything")
            return code if code >= 0 else 128 - code
        if final:
            child.done = True
            return None
        if now - child.started_at >= self.stable_s:
            child.restarts = 0
        if child.restarts >= spec.max_restarts:
            child.done = True
            self.log(f"{spec.name}: not respawning, it died {child.restarts + 1} times in a row"
                     + (": stopping everything" if spec.required else ""))
            return (code if code >= 0 else 128 - code) if spec.required else None
        delay = min(spec.respawn_delay * 2 ** child.restarts, self.max_backoff)
        child.restarts += 1
        child.next_start = now + delay
        self.log(f"respawning {spec.name} in {delay:g} s (restart {child.restarts}/{spec.max_restarts})")
        return None

    def _restart_group(self, child: _Child, code: int) -> None:
        """Stops the other live members of ``child``'s group (SIGINT now, SIGKILL after sigint_timeout); their
        exits then respawn them as any death would."""
        for other in self._live():
            if other is not child and other.spec.group == child.spec.group and other.kill_at is None:
                self.log(f"{child.spec.name} {_describe_exit(code)}: restarting {other.spec.name} too "
                         f"(group {child.spec.group})")
                self._kill_group(other.proc.pid, signal.SIGINT)
                other.kill_at = time.monotonic() + self.sigint_timeout

    def _kill_overdue(self, now: float) -> None:
        for child in self._live():
            if child.kill_at is not None and now >= child.kill_at:
                self._kill_group(child.proc.pid, signal.SIGKILL)
                child.kill_at = None

    def _kill_group(self, pgid: int, sig: int) -> None:
        try:
            os.killpg(pgid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def _live(self) -> list[_Child]:
        return [c for c in self.children if c.proc is not None]

    def _reap(self, stopping: bool) -> int | None:
        result = None
        for child in self._live():
            code = child.proc.poll()
            if code is not None:
                outcome = self._on_exit(child, code, stopping)
                if result is None:
                    result = outcome
        return result

    # ---- signals

    def _on_signal(self, signum: int, frame: Any) -> None:
        if not self._interrupts:
            self._first_signal = signum
        self._interrupts += 1
        self._wake.set()

    def interrupt(self) -> None:
        """What Ctrl-C does (usable from another thread): begin the shutdown, or escalate it."""
        self._on_signal(signal.SIGINT, None)

    # ---- the main loop

    def run(self, install_signal_handlers: bool | None = None) -> int:
        """Runs to the end; call from the main thread (it spawns every child from the calling thread, which
        PR_SET_PDEATHSIG ties the children's lives to)."""
        if install_signal_handlers is None:
            install_signal_handlers = threading.current_thread() is threading.main_thread()
        previous = {}
        if install_signal_handlers:
            for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
                previous[sig] = signal.signal(sig, self._on_signal)
        code = 0
        try:
            self._fill_slots()
            code = self._supervise()
        finally:
            self._shutdown()
            if install_signal_handlers:
                for sig, handler in previous.items():
                    signal.signal(sig, handler)
        return code

    def _supervise(self) -> int:
        while True:
            if self._interrupts:
                self.log(f"{signal.Signals(self._first_signal).name}: stopping everything")
                return 128 + self._first_signal  # 130 for Ctrl-C
            if self._start_failed:
                self.log("a required process could not start: stopping everything")
                return 1
            result = self._reap(stopping=False)
            if result is not None:
                return result
            now = time.monotonic()
            self._kill_overdue(now)
            for child in self.children:
                if child.next_start is not None and now >= child.next_start:
                    self._start(child)
            self._fill_slots()
            if all(c.done for c in self.children) and not self._queue:
                self.log("every process has exited", routine=True)
                return 0
            self._wake.wait(self.poll)
            self._wake.clear()

    def _shutdown(self) -> None:
        self._queue.clear()  # what has not started, never starts
        for child in self.children:
            child.next_start = None
        self._reap(stopping=True)
        stages = [(signal.SIGINT, self.sigint_timeout), (signal.SIGTERM, self.sigterm_timeout),
                  (signal.SIGKILL, 5.0)]
        interrupts_seen = self._interrupts
        for sig, timeout in stages:
            live = self._live()
            if not live:
                break
            self.log(f"sending {sig.name} to {', '.join(c.spec.name for c in live)}")
            for child in live:
                self._kill_group(child.proc.pid, sig)
            deadline = time.monotonic() + timeout
            while self._live() and time.monotonic() < deadline:
                if self._interrupts > interrupts_seen:  # another Ctrl-C: go to the next signal now
                    interrupts_seen = self._interrupts
                    break
                self._wake.wait(self.poll)
                self._wake.clear()
                self._reap(stopping=True)
        for child in self._live():  # only a process stuck in the kernel survives SIGKILL this long
            try:
                child.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.log(f"{child.spec.name} (pid {child.proc.pid}) does not die")
        self._reap(stopping=True)
        for child in self.children:
            if child.reader is not None:
                child.reader.join(timeout=1.0)
