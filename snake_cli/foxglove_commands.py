"""`snake foxglove_node`: the live view of the graph over the Foxglove WebSocket protocol (the same node as
`ros2 run snake_atomic foxglove_node`; needs the package's `foxglove` extra)."""
from __future__ import annotations

import argparse

from snake_bag import BagError
from snake_bag.ros.foxglove_node import FoxgloveError, main

from .common import CommandError


def register(sub: argparse._SubParsersAction) -> None:
    """Add `snake foxglove_node` to the `snake` subcommands."""
    p = sub.add_parser("foxglove_node", help="serve the graph's topics to Foxglove on ws://127.0.0.1:8765 (the foxglove extra)",
                       description="Serve every topic of the graph (raw CDR, ros2msg schemas, latched topics to late "
                                   "clients, /clock as the timeline) over the Foxglove WebSocket protocol. The same node as "
                                   "`ros2 run snake_atomic foxglove_node`; defaults in config/foxglove.yaml.")
    p.add_argument("--host", default=None, help="interface to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=None, help="TCP port (default 8765; 0 = any free port, logged)")
    p.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=None,
                   help="everything after it goes to ROS, e.g. --ros-args -p exclude:=[/rosout] --params-file FILE")
    p.set_defaults(run=run_foxglove_node)


def foxglove_argv(host: str | None = None, port: int | None = None, ros_args: list[str] | None = None) -> list[str]:
    """rclpy's argv of the node: the user's --ros-args, then --host/--port as parameters (they win)."""
    extra = [a for a in (ros_args or []) if a != "--ros-args"]
    if host is not None:
        extra += ["-p", f"host:={host}"]
    if port is not None:
        extra += ["-p", f"port:={port}"]
    return ["foxglove_node"] + (["--ros-args", *extra] if extra else [])


def run_foxglove_node(args: argparse.Namespace) -> int:
    """`snake foxglove_node`: run the node until Ctrl-C; a bad --port, missing extra or busy port in one line."""
    if args.port is not None and not 0 <= args.port <= 65535:
        raise CommandError(f"--port {args.port}: expected 0..65535")
    try:
        return main(foxglove_argv(args.host, args.port, args.ros_args))
    except (FoxgloveError, BagError) as exc:
        raise CommandError(str(exc)) from None
