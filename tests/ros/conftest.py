"""Fixtures of the ROS tests."""

import threading

import pytest


@pytest.fixture
def in_process_graph(monkeypatch):
    """``make(name, namespace="/arm0")`` creates a node in one private-domain context spun on a thread
    (for tests of protocol classes against scripted peers, without process start-up costs)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import MultiThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from tests.ros.graph import new_domain_id

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    context = Context()
    rclpy.init(context=context, domain_id=new_domain_id(), signal_handler_options=SignalHandlerOptions.NO)
    executor = MultiThreadedExecutor(context=context)
    nodes = []

    def make(name: str, namespace: str = "/arm0"):
        node = rclpy.create_node(name, namespace=namespace, context=context)
        executor.add_node(node)
        nodes.append(node)
        return node

    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    yield make
    stop.set()
    thread.join(timeout=10)  # before shutdown: a spinning executor must not see its guard condition destroyed
    executor.shutdown()
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown(context=context)
