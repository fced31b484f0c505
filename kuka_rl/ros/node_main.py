"""The one `main` every node uses: init, spin one executor, the Jazzy shutdown idiom, exit codes."""

from __future__ import annotations

import faulthandler
import os
import sys
import threading
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from kuka_rl.ros.params import ParameterError
from kuka_rl.stop_signals import stop_on_signals

#: Seconds the teardown (destroy the node, shut the context down) may take once the node's work is saved:
#: past it the stacks go to stderr and the process exits with its own code; a second watchdog in C (it needs
#: no GIL) exits with 1 after twice as long. A DDS teardown that hangs must not hold a launcher or a test.
TEARDOWN_GRACE_S = 15.0
SPIN_PERIOD_S = 0.1  # the longest a signal waits for the spin loop to see it when no callback is due


def run_node(make_node: Callable[[], Node], name: str, args: list[str] | None = None,
             done: Callable[[Node], bool] | None = None, exit_code: Callable[[Node], int] | None = None) -> int:
    """Spin `make_node()` until Ctrl-C / SIGTERM (or until `done(node)`); 2 for invalid parameters,
    else `exit_code(node)` (0 by default).

    A signal ends the spin between callbacks, never inside one (kuka_rl.stop_signals): a learner storing an
    episode finishes it before `destroy_node` checkpoints. A second signal stops at once.
    One executor for the node's life: `rclpy.spin_once(node)` would build a new one each call.
    """
    problem = command_line_problem(sys.argv if args is None else args)
    if problem is None:
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except _rclpy.RCLError as error:  # a malformed -p / --params-file / -r: rcl's own message, not a traceback
            problem = _invalid_ros_args(error)
    if problem is not None:
        print(f"{name}: {problem}", file=sys.stderr)
        return 2
    node = None
    code = 0
    with stop_on_signals() as stop:
        try:
            node = make_node()
            executor = SingleThreadedExecutor()
            executor.add_node(node)
            while rclpy.ok() and not stop.is_set() and not (done is not None and done(node)):
                executor.spin_once(timeout_sec=SPIN_PERIOD_S)
            if exit_code is not None:
                code = exit_code(node)
        except ParameterError as error:
            print(f"{name}: invalid parameters: {error}", file=sys.stderr)
            code = 2
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except Exception:
            if rclpy.ok():  # a real error; otherwise a callback was cut short by a second Ctrl-C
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


def command_line_problem(argv: list[str]) -> str | None:
    """What is wrong with a node's command line, or None: rclpy ignores arguments outside ``--ros-args``, so
    ``sim_node -p seed:=5`` would run with seed 0 without a word."""
    try:
        extra = remove_ros_args(list(argv))[1:]
    except _rclpy.RCLError as error:
        return _invalid_ros_args(error)
    if extra:
        return (f"unexpected argument(s) {' '.join(extra)!r}: node parameters go after --ros-args, e.g. "
                "--ros-args -p seed:=5 (docs/interfaces.md)")
    return None


def _invalid_ros_args(error: Exception) -> str:
    """rcl's parse error without its C source locations."""
    return f"invalid --ros-args: {str(error).split(', at /')[0]}"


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
