"""The one `main` every node uses: init, spin one executor, the Jazzy shutdown idiom, exit codes."""

from __future__ import annotations

import sys
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from kuka_rl.ros.params import ParameterError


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
            raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
