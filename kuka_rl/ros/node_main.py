"""The one `main` every node uses: init, spin one executor, the Jazzy shutdown idiom, exit codes."""

from __future__ import annotations

import faulthandler
import os
import sys
import threading
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from kuka_rl.ros.params import ParameterError

#: Seconds the teardown (destroy the node, shut the context down) may take once the node's work is saved:
#: past it the stacks go to stderr and the process exits with its own code; a second watchdog in C (it needs
#: no GIL) exits with 1 after twice as long. A DDS teardown that hangs must not hold a launcher or a test.
TEARDOWN_GRACE_S = 15.0


def run_node(make_node: Callable[[], Node], name: str, args: list[str] | None = None,
             done: Callable[[Node], bool] | None = None, exit_code: Callable[[Node], int] | None = None) -> int:
    """Spin `make_node()` until Ctrl-C / SIGTERM (or until `done(node)`); 2 for invalid parameters,
    else `exit_code(node)` (0 by default).

    One executor for the node's life: `rclpy.spin_once(node)` would build a new one each call.
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = make_node()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        if done is None:
            executor.spin()
        else:
            while rclpy.ok() and not done(node):
                executor.spin_once(timeout_sec=0.1)
        if exit_code is not None:
            code = exit_code(node)
    except ParameterError as error:
        print(f"{name}: invalid parameters: {error}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():  # a real error; otherwise a callback was cut short by Ctrl-C / SIGTERM
            code = 1
            raise
    finally:
        cancel = _arm_teardown_watchdog(name, code)
        try:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            cancel()
    return code


def _arm_teardown_watchdog(name: str, code: int) -> Callable[[], None]:
    """Returns its cancel (run_node also runs inside tests and tools that go on after it)."""
    err = sys.__stderr__  # a real file descriptor, also under pytest's capture

    def expire() -> None:
        print(f"{name}: teardown took over {TEARDOWN_GRACE_S:g} s; exiting with {code} (its work is saved). "
              "Where it hung:", file=err, flush=True)
        faulthandler.dump_traceback(file=err, all_threads=True)
        os._exit(code)

    timer = threading.Timer(TEARDOWN_GRACE_S, expire)
    timer.daemon = True
    timer.start()
    faulthandler.dump_traceback_later(2 * TEARDOWN_GRACE_S, exit=True, file=err)

    def cancel() -> None:
        timer.cancel()
        faulthandler.cancel_dump_traceback_later()

    return cancel
