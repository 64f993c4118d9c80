"""How snake_bag's long-running nodes (recorder_node, foxglove_node) start and stop: one place.

As every node of the package: rclpy started by ros_interface.init (parameter files bounded and checked,
SIGINT and SIGTERM a stop flag, never an exception, the context valid until the end), the node spun in
short waits until the flag, then closed (its own ending: the bag finished, the server stopped) while rclpy still
runs, destroyed, and rclpy shut down. Exit 0 on a signal, no traceback."""
from __future__ import annotations

from typing import Callable, TypeVar

import rclpy

import snake_msgs_json
from snake_sim_node.ros import ros_interface as ri
from snake_sim_node.ros import shutdown

N = TypeVar("N")


def run_node(make_node: Callable[[], N], args: list[str] | None) -> N | None:
    """Start rclpy with `args`, make the node, spin it until Ctrl-C / SIGTERM, then node.close(),
    destroy_node() and shut rclpy down; the closed node (None when interrupted before it existed).
    ros_interface.StartupError (one line) for ROS arguments or a parameter file that cannot be used;
    what make_node raises (the node's own errors) is raised after rclpy is shut down."""
    try:
        snake_msgs_json.check_param_files(args)
    except snake_msgs_json.PayloadError as exc:
        raise ri.StartupError(str(exc)) from None
    ri.init(args)
    node = None
    try:
        if not shutdown.requested():   # a signal during the imports or rclpy's start: the node is not made
            node = make_node()
            ri.spin(node)   # until SIGINT / SIGTERM (the stop flag)
    finally:
        try:
            if node is not None:
                try:
                    node.close()
                finally:
                    node.destroy_node()
        finally:
            rclpy.try_shutdown()
    return node
