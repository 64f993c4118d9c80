"""Entry point of the `snake` command (and of the per-node console scripts)."""
from __future__ import annotations

import importlib
import sys

from .common import CommandError, Parser, USAGE_ERROR

# Each module registers its subcommands (`register(sub)`), in the order `snake --help` lists them.
COMMAND_MODULES = ["snake_cli.sim_commands", "snake_cli.search_commands", "snake_cli.learn_commands",
                   "snake_cli.node_commands", "snake_cli.bag_commands", "snake_cli.foxglove_commands", "snake_cli.traverse_commands",
                   "snake_cli.docs_commands"]


def build_parser() -> Parser:
    parser = Parser(prog="snake", description="snake_atomic: snake robot locomotion by atomic actions (ROS 2 Jazzy)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from snake_sim_node.core.config import ConfigError

    try:
        parser = build_parser()
    except ConfigError as exc:   # a config file some options take their defaults from (snake_params.yaml) is bad
        sys.stderr.write(f"snake: error: {exc}\n")
        return USAGE_ERROR
    args = parser.parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except CommandError as exc:
        sys.stderr.write(f"snake {args.command}: error: {exc}\n")
        return USAGE_ERROR
    except KeyboardInterrupt:
        sys.stderr.write(f"snake {args.command}: interrupted\n")
        return 130


def _node(name: str) -> int:
    return main([name, *sys.argv[1:]])


def sim_node() -> int:
    return _node("sim_node")


def executor_node() -> int:
    return _node("executor_node")


def planner_node() -> int:
    return _node("planner_node")


def recorder_node() -> int:
    return _node("recorder_node")


def replay_node() -> int:
    return _node("replay_node")


def foxglove_node() -> int:
    return _node("foxglove_node")


if __name__ == "__main__":
    sys.exit(main())
