"""`snake record`, `replay` (and the entries of `recorder_node`, `replay_node` in `snake --help`): record the
graph's topics into a bag and play a bag back (each starts a ROS node: snake_bag.ros.recorder_node / replay_node)."""
from __future__ import annotations

import argparse

from rclpy.parameter import Parameter

from snake_bag import BagError
from snake_bag.ros import recorder_node, replay_node

from .common import CommandError, emit_json, non_negative_float, non_negative_int, positive_float


def register(sub: argparse._SubParsersAction) -> None:
    """Add `snake recorder_node`, `record`, `replay_node` and `replay` to the `snake` subcommands."""
    # (snake_cli.main runs the node's own main: these are the entries of `snake --help`)
    sub.add_parser("recorder_node", help="the recorder node (same as `ros2 run snake_atomic recorder_node`; "
                   "`recorder_node --help`)", add_help=False)

    p = sub.add_parser("record", help="record the graph's topics into a rosbag2/MCAP bag until Ctrl-C")
    p.add_argument("topics", nargs="*", help="topics to record (default: all, discovered as they appear)")
    p.add_argument("-o", "--output", default="", help="bag folder to create (default: runs/bag_<date-time>)")
    p.add_argument("--regex", default="", help="also record topics matching this regular expression")
    p.add_argument("--exclude", action="append", default=None, help="a topic not to record (repeatable)")
    p.add_argument("--exclude-regex", default="", help="do not record topics matching this regular expression")
    p.add_argument("--include-hidden", action="store_true", help="also record hidden topics")
    p.add_argument("--max-bag-size", type=non_negative_int, default=None, help="split the .mcap file after this many bytes")
    p.add_argument("--max-bag-duration", type=non_negative_float, default=None, help="split the .mcap file after this many seconds")
    p.set_defaults(run=run_record)

    sub.add_parser("replay_node", help="the player node (same as `ros2 run snake_atomic replay_node`; "
                   "`replay_node --help`)", add_help=False)

    p = sub.add_parser("replay", help="play a bag back with its recorded timing and QoS")
    p.add_argument("bag", help="bag folder (or .mcap file)")
    p.add_argument("--rate", type=positive_float, default=None, help="playback speed factor (default 1)")
    p.add_argument("--loop", action="store_true", help="play again and again until Ctrl-C")
    p.add_argument("--topics", nargs="+", default=None, help="play only these topics")
    p.add_argument("--exclude", nargs="+", default=None, help="do not play these topics")
    p.add_argument("--start-offset", type=non_negative_float, default=None, help="start this many seconds into the bag")
    p.add_argument("--delay", type=non_negative_float, default=None, help="seconds to wait for subscribers before playing")
    p.add_argument("--wait-for-subscribers", action="store_true",
                   help="start as soon as every (non-latched) topic has a subscriber, waiting at most --delay s")
    p.add_argument("--clock", type=non_negative_float, default=None,
                   help="publish /clock at this rate (Hz) from the bag time when the bag has no /clock")
    p.add_argument("--json", action="store_true", help="print the playback summary as JSON")
    p.set_defaults(run=run_replay)


def run_record(args: argparse.Namespace) -> int:
    """`snake record`: the recorder node with the command's options as parameter overrides."""
    overrides = [Parameter("bag", value=args.output), Parameter("regex", value=args.regex),
                 Parameter("exclude_regex", value=args.exclude_regex),
                 Parameter("include_hidden", value=args.include_hidden)]
    if args.topics:
        overrides.append(Parameter("topics", value=list(args.topics)))
    if args.exclude is not None:
        overrides.append(Parameter("exclude", value=list(args.exclude)))
    if args.max_bag_size is not None:
        overrides.append(Parameter("max_bag_size", value=args.max_bag_size))
    if args.max_bag_duration is not None:
        overrides.append(Parameter("max_bag_duration", value=args.max_bag_duration))
    try:
        return recorder_node.record(["snake"], overrides)
    except BagError as exc:
        raise CommandError(str(exc)) from None


def run_replay(args: argparse.Namespace) -> int:
    """`snake replay`: play a bag with the command's options as parameter overrides; --json prints the summary."""
    overrides = [Parameter("bag", value=args.bag), Parameter("loop", value=args.loop),
                 Parameter("wait_for_subscribers", value=args.wait_for_subscribers)]
    for key, value in (("rate", args.rate), ("start_offset", args.start_offset), ("delay", args.delay),
                       ("clock", args.clock)):
        if value is not None:
            overrides.append(Parameter(key, value=float(value)))
    if args.topics:
        overrides.append(Parameter("topics", value=list(args.topics)))
    if args.exclude:
        overrides.append(Parameter("exclude", value=list(args.exclude)))
    try:
        summary = replay_node.play(["snake"], overrides)
    except BagError as exc:
        raise CommandError(str(exc)) from None
    if args.json:
        emit_json({"schema": "snake_atomic/replay@1", **summary})
    return 0
