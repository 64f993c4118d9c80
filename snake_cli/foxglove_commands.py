"""The entry of `snake foxglove_node` in `snake --help`: the live view of the graph over the Foxglove WebSocket
protocol (snake_cli.main runs the node's own main, the same as `ros2 run snake_atomic foxglove_node`; needs the
package's `foxglove` extra)."""
from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    """Add `snake foxglove_node` to the `snake` subcommands (its entry in `snake --help`)."""
    sub.add_parser("foxglove_node", help="serve the graph's topics to Foxglove on ws://127.0.0.1:8765 (the foxglove "
                   "extra; `foxglove_node --help`)", add_help=False)
