"""A test's listener as its own process (one DDS participant per process keeps discovery quick here):

    python tests/ros/listen.py [x y yaw]

With a pose, first puts ros_world's robot there (its spawn parameter, reset_simulation, unpause_physics) and prints
"ready"; then prints every cmd_vel as "<monotonic s> <v> <omega>", until SIGTERM.
"""

from __future__ import annotations

import signal
import sys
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


def main() -> None:
    signal.signal(signal.SIGTERM, _stop)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("lyapnav_test_listener")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    node.create_subscription(Twist, "cmd_vel", lambda m: print(time.monotonic(), m.linear.x, m.angular.z,
                                                               flush=True), 10)
    if len(sys.argv) == 4:
        params = AsyncParameterClient(node, "lyapnav_world")
        params.wait_for_services(timeout_sec=60)
        spawn = Parameter("spawn", Parameter.Type.DOUBLE_ARRAY, [float(v) for v in sys.argv[1:4]])
        executor.spin_until_future_complete(params.set_parameters([spawn]), timeout_sec=60)
        for name in ("reset_simulation", "unpause_physics"):
            client = node.create_client(Empty, name)
            client.wait_for_service(timeout_sec=60)
            executor.spin_until_future_complete(client.call_async(Empty.Request()), timeout_sec=60)
        print("ready", flush=True)
    while running:
        executor.spin_once(timeout_sec=0.02)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
