"""lyapnav on a ROS 2 graph: the shared rclpy plumbing of the policy node (pipeline/drive.py), the world served as a
robot (pipeline/ros_world.py) and the ROS 2 evaluation engine (pipeline/ros/engine.py).

These are the only modules that import rclpy (the `ros` extra); what they compute lives in pure functions
(envs/observation.py, envs/scan.py), tested without a graph.
"""

from __future__ import annotations

from envs.config import ConfigError

INSTALL = 'pip install -e ".[ros]"'


def require_ros(what: str) -> None:
    """ConfigError in one sentence, naming the install, unless rclpy and the messages lyapnav uses import."""
    try:
        import geometry_msgs.msg  # noqa: F401
        import nav_msgs.msg  # noqa: F401
        import rclpy  # noqa: F401
        import rosgraph_msgs.msg  # noqa: F401
        import sensor_msgs.msg  # noqa: F401
        import std_srvs.srv  # noqa: F401
    except ImportError as err:
        raise ConfigError(f"{what} is invalid here: it needs ROS 2's Python client, which is not installed "
                          f"({err.name} is missing); install lyapnav's ros extra with {INSTALL}.") from None
