"""Helpers for tests that start real ROS 2 node processes on real DDS.

Isolation: every ``Graph`` gets its own ROS_DOMAIN_ID (from the pid and a counter, in 1..101, where
Fast DDS's port arithmetic is safe) and ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST. Everything has a
timeout, and ``Graph.__exit__`` always stops the children (SIGINT, then SIGKILL)::

    with Graph() as g:
        sim = g.start("sim_node.sim_node", namespace="/arm0", params={"seed": 3})
        sim.wait_for_log("ready", timeout=20)
        with g.client() as c:  # an in-test rclpy node in the same domain
            ...
"""

from __future__ import annotations

import contextlib
import itertools
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
_counter = itertools.count()


def new_domain_id() -> int:
    """A domain id for one test, 1..101, distinct for consecutive calls in one process and never one another
    pytest-xdist worker can pick: worker k of n takes the ids k + 1 + n j (its ROS tests may run beside the other
    worker's, whatever the scheduler does with their xdist_group)."""
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw") or 0)
    workers = max(1, int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")))
    return 1 + worker % workers + workers * ((os.getpid() * 7 + next(_counter) * 29) % (101 // workers))


def ros_env(domain_id: int, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    env = dict(os.environ)
    env.update({
        "ROS_DOMAIN_ID": str(domain_id),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "PYTHONUNBUFFERED": "1",
        "PYTHONFAULTHANDLER": "1",  # SIGABRT on a hung child (NodeProcess.wait) prints every thread's stack
        "RCUTILS_COLORIZED_OUTPUT": "0",
        "RCUTILS_LOGGING_BUFFERED_STREAM": "0",
        "PYTHONPATH": os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep),
    })
    env.update(extra or {})
    return env


def _param_arg(name: str, value: Any) -> str:
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, list | tuple):
        text = "[" + ",".join(_param_text(v) for v in value) + "]"
    else:
        text = _param_text(value)
    return f"{name}:={text}"


def _param_text(value: Any) -> str:
    if isinstance(value, str):
        return value if value else "''"
    return repr(value)


class NodeProcess:
    """One node as a child process; output goes to a log file (no pipe to fill up)."""

    def __init__(self, module: str, args: Sequence[str], env: Mapping[str, str], log_dir: Path, name: str,
                 prefix: Sequence[str] = ()) -> None:
        self.name = name
        self.log_path = log_dir / f"{name}.log"
        self._log = self.log_path.open("wb")
        self.proc = subprocess.Popen([*prefix, sys.executable, "-m", module, *args], env=dict(env), cwd=str(REPO),
                                     stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True)

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def wait_for_log(self, pattern: str, timeout: float) -> re.Match:
        deadline = time.monotonic() + timeout
        regex = re.compile(pattern)
        while time.monotonic() < deadline:
            match = regex.search(self.log())
            if match:
                return match
            if not self.alive():
                break
            time.sleep(0.05)
        match = regex.search(self.log())
        if match:
            return match
        raise AssertionError(f"{self.name}: no {pattern!r} in the log within {timeout} s "
                             f"(alive={self.alive()}):\n{self.log()[-3000:]}")

    def wait(self, timeout: float) -> int:
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(signal.SIGABRT)  # faulthandler: where it hangs, into the log
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout=10)
            raise AssertionError(f"{self.name} did not exit within {timeout} s:\n{self.log()[-6000:]}") from None

    def stop(self, timeout: float = 30.0) -> None:
        """SIGINT, then SIGKILL if it has not exited within ``timeout``: generous, since a node that saves its
        checkpoint on the way out can take many seconds on a loaded 2-core machine (the wait ends when it exits)."""
        if self.alive():
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=timeout)
        self._log.close()

    def kill(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=5.0)


class Graph:
    """A set of node processes in one private domain; stops them all on exit."""

    def __init__(self, domain_id: int | None = None, env: Mapping[str, str] | None = None) -> None:
        self.domain_id = new_domain_id() if domain_id is None else domain_id
        self.env = ros_env(self.domain_id, env)
        self._tmp = tempfile.TemporaryDirectory(prefix="kuka_rl_graph_")
        self.dir = Path(self._tmp.name)
        self.processes: list[NodeProcess] = []

    def start(self, module: str, *, namespace: str = "", params: Mapping[str, Any] | None = None,
              params_file: str | Path | None = None, name: str | None = None,
              prefix: Sequence[str] = ()) -> NodeProcess:
        """``module`` e.g. "sim_node.sim_node"; params become ``-p name:=value``; ``prefix`` runs it through a
        command that then execs it, keeping its pid (``ip netns exec <ns>``: the node in a network namespace)."""
        args = ["--ros-args"]
        if namespace:
            args += ["-r", f"__ns:={namespace}"]
        if params_file is not None:
            args += ["--params-file", str(params_file)]
        for key, value in (params or {}).items():
            args += ["-p", _param_arg(key, value)]
        label = name or (module.split(".")[-1] + namespace.replace("/", "_"))
        process = NodeProcess(module, args, self.env, self.dir, f"{label}-{len(self.processes)}", prefix)
        self.processes.append(process)
        return process

    def client(self) -> RosClient:
        return RosClient(self.domain_id)

    def __enter__(self) -> Graph:
        return self

    def __exit__(self, *exc: object) -> None:
        for process in reversed(self.processes):
            try:
                process.stop()
            except Exception:  # noqa: BLE001 - keep stopping the others
                process.kill()
        self._tmp.cleanup()


class RosClient:
    """An rclpy node inside the test process, on its own context in the graph's domain."""

    def __init__(self, domain_id: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        saved = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        try:
            self.context = Context()
            rclpy.init(context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO)
        finally:
            if saved is None:
                os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
            else:
                os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = saved
        self.node = rclpy.create_node(f"test_client_{os.getpid()}", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return predicate()

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def collect(self, msg_type: Any, topic: str, qos: Any = 10) -> list:
        """Subscribes and returns the list the messages are appended to."""
        got: list = []
        self.node.create_subscription(msg_type, topic, got.append, qos)
        return got

    def call(self, client: Any, request: Any, timeout: float, attempts: int = 1) -> Any:
        """The service's answer; with ``attempts`` > 1 an unanswered request is sent again (for idempotent
        services: a response can be lost while the server's response writer is still matching the client)."""
        for _ in range(attempts):
            future = client.call_async(request)
            if self.spin_until(future.done, timeout):
                return future.result()
            client.remove_pending_request(future)
        raise AssertionError(f"service {client.srv_name} did not answer within {timeout} s, {attempts} request(s)")

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()

    def __enter__(self) -> RosClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@contextlib.contextmanager
def graph(**kwargs: Any) -> Iterator[Graph]:
    with Graph(**kwargs) as g:
        yield g
