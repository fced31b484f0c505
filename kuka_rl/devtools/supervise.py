"""Process supervision: what `ros2 launch` does with processes (launch is not installable here).

``Launcher(specs).run()`` starts every ``ProcessSpec`` as a child process and then:

- prefixes each line a child writes (stdout and stderr) with its name: ``[arm0/sim_node] ...``;
- respawns a child marked ``respawn`` when it dies, at most ``max_restarts`` times in a row, waiting
  ``respawn_delay`` seconds, doubling up to ``MAX_BACKOFF_S`` (a child that ran ``STABLE_S`` seconds
  starts a new series); every death and restart is logged as ``[launch] ...``;
- ends the launch when a ``required`` child exits (the learner once its episode budget is spent) and
  returns that child's exit code; also when every child has exited for good;
- on Ctrl-C (SIGINT) or SIGTERM: SIGINT to every child, ``sigint_timeout`` to exit (the nodes' shutdown
  idiom), then SIGTERM, ``sigterm_timeout``, then SIGKILL. A second Ctrl-C escalates at once. Returns 130
  (128 + the signal: 143 for SIGTERM).

No orphans: each child runs in its own process group (so one SIGINT reaches it and whatever it spawned,
and the terminal's Ctrl-C reaches only the launcher, which forwards it once), and is started with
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
from typing import Any, TextIO

MAX_BACKOFF_S = 30.0
STABLE_S = 30.0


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


def _pdeathsig_preexec():
    """A preexec_fn that asks Linux to SIGKILL the child when the launcher dies (None elsewhere)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        import ctypes

        prctl = ctypes.CDLL(None, use_errno=True).prctl  # resolved here, in the parent
    except (OSError, AttributeError):
        return None
    parent = os.getpid()

    def preexec() -> None:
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
    next_start: float | None = None  # pending respawn time
    reader: threading.Thread | None = None
    done: bool = False  # exited for good


def _describe_exit(code: int) -> str:
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exited with code {code}"


class Launcher:
    """Runs ``ProcessSpec`` children until a required one exits, all have exited, or it is interrupted."""

    def __init__(self, specs: list[ProcessSpec], out: TextIO | None = None, sigint_timeout: float = 5.0,
                 sigterm_timeout: float = 3.0, poll: float = 0.05, stable_s: float = STABLE_S,
                 max_backoff: float = MAX_BACKOFF_S):
        names = [s.name for s in specs]
        if not specs:
            raise ValueError("nothing to launch")
        if len(set(names)) != len(names):
            raise ValueError(f"process names must be unique: {names}")
        self.children = [_Child(spec) for spec in specs]
        self.out = out if out is not None else sys.stdout
        self.sigint_timeout, self.sigterm_timeout = sigint_timeout, sigterm_timeout
        self.poll, self.stable_s, self.max_backoff = poll, stable_s, max_backoff
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._interrupts = 0  # Ctrl-C / SIGTERM / SIGHUP count
        self._first_signal = signal.SIGINT
        self._start_failed = False  # a required process could not be started
        self._preexec = _pdeathsig_preexec()

    # ---- output

    def log(self, text: str) -> None:
        self._write(f"[launch] {text}\n")

    def _write(self, text: str) -> None:
        with self._lock:
            try:
                self.out.write(text)
                self.out.flush()
            except (ValueError, OSError):  # output closed (e.g. a closed pipe): keep managing the children
                pass

    def _pump(self, name: str, stream: Any) -> None:
        prefix = f"[{name}] "
        for raw in iter(stream.readline, b""):
            line = raw.decode("utf-8", errors="replace").rstrip("\r\n")
            self._write(prefix + line + "\n")
        stream.close()

    # ---- processes

    def _start(self, child: _Child) -> None:
        spec = child.spec
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")  # children's lines arrive as they are written
        env.update(spec.env or {})
        try:
            proc = subprocess.Popen(spec.argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, env=env, cwd=spec.cwd, start_new_session=True,
                                    preexec_fn=self._preexec)
        except OSError as error:
            self.log(f"{spec.name}: cannot start {spec.argv[0]!r}: {error}")
            child.proc, child.done = None, True
            if spec.required:
                self._start_failed = True
            return
        child.proc, child.started_at, child.next_start = proc, time.monotonic(), None
        child.reader = threading.Thread(target=self._pump, args=(spec.name, proc.stdout), daemon=True)
        child.reader.start()
        self.log(f"started {spec.name} (pid {proc.pid})")

    def _on_exit(self, child: _Child, code: int, stopping: bool) -> int | None:
        """Handles one child's death; returns an exit code when the launch should end."""
        spec, now = child.spec, time.monotonic()
        self.log(f"{spec.name} (pid {child.proc.pid}) {_describe_exit(code)}")
        # start_new_session made the child the leader of group <pid>: what it spawned and left behind
        # is still in that group; kill it now, while the id cannot have been reused
        self._kill_group(child.proc.pid, signal.SIGKILL)
        child.proc = None
        if stopping:
            child.done = True
            return None
        if spec.required:
            child.done = True
            self.log(f"{spec.name} is required: stopping everything")
            return code if code >= 0 else 128 - code
        if not spec.respawn:
            child.done = True
            return None
        if now - child.started_at >= self.stable_s:
            child.restarts = 0
        if child.restarts >= spec.max_restarts:
            child.done = True
            self.log(f"{spec.name}: not respawning, it died {child.restarts + 1} times in a row")
            return None
        delay = min(spec.respawn_delay * 2 ** child.restarts, self.max_backoff)
        child.restarts += 1
        child.next_start = now + delay
        self.log(f"respawning {spec.name} in {delay:g} s (restart {child.restarts}/{spec.max_restarts})")
        return None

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
            for child in self.children:
                self._start(child)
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
            for child in self.children:
                if child.next_start is not None and now >= child.next_start:
                    self._start(child)
            if all(c.done for c in self.children):
                self.log("every process has exited")
                return 0
            self._wake.wait(self.poll)
            self._wake.clear()

    def _shutdown(self) -> None:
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
