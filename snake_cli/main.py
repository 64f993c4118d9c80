"""Entry point of the `snake` command. `snake NODE ARGS` runs the node's own main (its console script's, and
what `ros2 run snake_atomic NODE` starts) with ARGS."""
from __future__ import annotations

import os
import sys

# First, before the imports below (0.2 s) and a command's own (rclpy, PyBullet: seconds): a Ctrl-C or SIGTERM
# during them sets a flag instead of a KeyboardInterrupt traceback (issue 15, R5). Standard library only.
from snake_ros import shutdown

# The long-running nodes keep the flag (they stop on it, and exit 0 before they start when it is set already);
# every other command gets Python's own handling back once it is parsed (a KeyboardInterrupt: exit 130).
if __name__ == "__main__" or os.path.basename(sys.argv[0]) == "snake":
    shutdown.install()

# The ROS 2 nodes, each with its module's main(argv): the target of its console script (setup.py), of
# `ros2 run` (resource/lib/NODE: `python -m MODULE`) and of `snake NODE`.
NODES = {"sim_node": "snake_sim_node.ros.sim_node", "executor_node": "snake_sim_node.ros.executor_node",
         "planner_node": "snake_planner_node.ros.planner_node", "twin_node": "snake_sim_node.ros.twin_node",
         "recorder_node": "snake_bag.ros.recorder_node", "replay_node": "snake_bag.ros.replay_node",
         "foxglove_node": "snake_bag.ros.foxglove_node"}

import importlib  # noqa: E402

from snake_config.loader import ConfigError  # noqa: E402

from .common import CommandError, Parser, USAGE_ERROR  # noqa: E402

# Which module registers each subcommand (`register(sub)`), in the order `snake --help` lists them. A command
# imports only its own module, with everything that module needs at its top: `snake plan` does not pay for
# rclpy, nor `snake actions` for scikit-learn (tests/test_cli.py checks this table against the modules).
COMMANDS = {
    "actions": "snake_cli.sim_commands", "terrains": "snake_cli.sim_commands", "simulate": "snake_cli.sim_commands",
    "plan": "snake_cli.search_commands",
    "collect": "snake_cli.learn_commands", "train": "snake_cli.learn_commands", "blend": "snake_cli.learn_commands",
    "evaluate": "snake_cli.learn_commands",
    "sim_node": "snake_cli.node_commands", "executor_node": "snake_cli.node_commands",
    "planner_node": "snake_cli.node_commands", "twin_node": "snake_cli.node_commands",
    "launch": "snake_cli.node_commands",
    "recorder_node": "snake_cli.record_commands", "record": "snake_cli.record_commands",
    "replay_node": "snake_cli.record_commands", "replay": "snake_cli.record_commands",
    "render": "snake_cli.render_commands", "bag": "snake_cli.bag_commands",
    "foxglove_node": "snake_cli.foxglove_commands",
    "traverse": "snake_cli.traverse_commands",
}


def build_parser(command: str | None = None) -> Parser:
    """The `snake` parser: every command's (for help and errors), or only `command`'s module's."""
    parser = Parser(prog="snake", description="snake_atomic: snake robot locomotion by atomic actions (ROS 2 Jazzy)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=Parser)
    modules = [COMMANDS[command]] if command in COMMANDS else list(dict.fromkeys(COMMANDS.values()))
    for name in modules:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run `snake ARGV...`; the exit code (2 with one line for a usage or command error, 130 on Ctrl-C)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in NODES:   # the node's own command line: `snake sim_node --ros-args ...`
        return int(importlib.import_module(NODES[argv[0]]).main(argv) or 0)
    try:
        parser = build_parser(argv[0] if argv else None)
    except ConfigError as exc:   # a config file some options take their defaults from (snake_params.yaml) is bad
        sys.stderr.write(f"snake: error: {exc}\n")
        return USAGE_ERROR
    args = parser.parse_args(argv)
    if shutdown.installed():
        if shutdown.requested():   # Ctrl-C / SIGTERM while the command was loading: nothing has started
            sys.stderr.write(f"snake {args.command}: interrupted\n")
            return 130
        shutdown.restore()
    run = args.run
    try:
        if isinstance(run, str):   # "module:function": a command whose heavy imports wait for good arguments
            module, _, function = run.partition(":")
            run = getattr(importlib.import_module(module), function)
        code = int(run(args) or 0)
        sys.stdout.flush()   # here, not at exit: a reader that closed the pipe is handled below
        return code
    except BrokenPipeError:
        return _closed_pipe()
    except CommandError as exc:
        sys.stderr.write(f"snake {args.command}: error: {exc}\n")
        return USAGE_ERROR
    except KeyboardInterrupt:
        sys.stderr.write(f"snake {args.command}: interrupted\n")
        return 130


CLOSED_PIPE = 141   # 128 + SIGPIPE: what a Unix tool whose reader went away (`snake actions | head`) exits with


def _closed_pipe() -> int:
    """The reader of stdout closed it: stop quietly (no BrokenPipeError traceback, no error at exit)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())   # Python's own flush at exit then writes nowhere
    except (OSError, ValueError):
        pass
    return CLOSED_PIPE


if __name__ == "__main__":
    sys.exit(main())
