"""A test's listener as its own process (one DDS participant per process keeps discovery quick here):

    python tests/ros/listen.py x y yaw

Puts ros_world's robot at (x, y, yaw) paused (pause_physics, its spawn parameter, reset_simulation) and prints
"ready"; then prints every cmd_vel as "<monotonic s> <v> <omega>", and answers the lines "pause" and "unpause" on
stdin by calling that service and printing "paused" / "unpaused", until SIGTERM or the end of stdin.
"""

from __future__ import annotations

import queue
import signal
import sys
import threading
import time

import rclpy
from geometry_msgs.msg import Twist
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Empty

running = True


def _stop(*_):
    global running
    running = False


def _stdin(lines: queue.Queue) -> None:
    for line in sys.stdin:
        lines.put(line.strip())
    _stop()


def main() -> None:
    signal.signal(signal.SIGTERM, _stop)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("lyapnav_test_listener")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    node.create_subscription(Twist, "cmd_vel", lambda m: print(time.monotonic(), m.linear.x, m.angular.z,
                                                               flush=True), 1000)
    clients = {name: node.create_client(Empty, f"{name}_physics") for name in ("pause", "unpause")}
    clients["reset"] = node.create_client(Empty, "reset_simulation")

    def call(name: str) -> None:
        clients[name].wait_for_service(timeout_sec=60)
        executor.spin_until_future_complete(clients[name].call_async(Empty.Request()), timeout_sec=60)

    call("pause")
    params = AsyncParameterClient(node, "lyapnav_world")
    params.wait_for_services(timeout_sec=60)
    spawn = Parameter("spawn", Parameter.Type.DOUBLE_ARRAY, [float(v) for v in sys.argv[1:4]])
    executor.spin_until_future_complete(params.set_parameters([spawn]), timeout_sec=60)
    call("reset")
    print("ready", flush=True)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=_stdin, args=(lines,), daemon=True).start()
    while running:
        executor.spin_once(timeout_sec=0.01)
        while not lines.empty():
            name = lines.get()
            call(name)
            print(f"{name}d", flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
