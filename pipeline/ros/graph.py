"""One rclpy session per process, spun until SIGINT, SIGTERM, a deadline or an error; what every ROS 2 entry
point of lyapnav shares. The node keeps ROS's own discovery defaults (a real robot needs its network); tests and CI
set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS_DOMAIN_ID of their own (tests/conftest.py)."""

from __future__ import annotations

import signal
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions


class Stop:
    """Set by SIGINT or SIGTERM (the handlers are installed while the session runs), or by `set`."""

    def __init__(self) -> None:
        self.signal: int | None = None
        self.error: BaseException | None = None

    def set(self, signum: int = 0, _frame=None) -> None:
        self.signal = signum

    def fail(self, err: BaseException) -> None:
        """A callback's error a user can fix: the session stops and re-raises it."""
        self.error, self.signal = err, 0

    @property
    def stopped(self) -> bool:
        return self.signal is not None


@contextmanager
def session(*nodes_of: Callable[[], Node]) -> Iterator[tuple[SingleThreadedExecutor, list[Node], Stop]]:
    """rclpy initialised (its own signal handlers off: ours stop the loop, so the node sends its last command),
    the nodes built and added to one executor; everything destroyed and shut down on exit."""
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = Stop()
    before = {s: signal.signal(s, stop.set) for s in (signal.SIGINT, signal.SIGTERM)}
    executor = SingleThreadedExecutor()
    nodes: list[Node] = []
    try:
        for make in nodes_of:
            nodes.append(make())
            executor.add_node(nodes[-1])
        yield executor, nodes, stop
    finally:
        for node in nodes:
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
        for s, handler in before.items():
            signal.signal(s, handler)


def serve_node(make: Callable[[Stop], Node], duration_s: float | None,
               last: Callable[[Node], None] | None = None) -> tuple[Node, Stop]:
    """One node (made with the session's Stop) spun until `duration_s`, SIGINT or SIGTERM; `last(node)` runs before it
    is destroyed (drive's final zero). Returns the node, for its counts, and the Stop, for the signal."""
    with session() as (executor, _, stop):
        node = make(stop)
        executor.add_node(node)
        try:
            spin(executor, stop, duration_s)
        finally:
            if last is not None:
                last(node)
            executor.remove_node(node)
            node.destroy_node()
    return node, stop


def spin(executor: SingleThreadedExecutor, stop: Stop, duration_s: float | None = None) -> None:
    """Run callbacks until `stop` or `duration_s` of wall time; a callback's recorded error is raised here."""
    end = None if duration_s is None else time.monotonic() + duration_s
    while not stop.stopped and (end is None or time.monotonic() < end):
        executor.spin_once(timeout_sec=0.02)
    if stop.error is not None:
        raise stop.error
