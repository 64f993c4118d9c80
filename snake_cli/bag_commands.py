"""`snake bag info|recover`: tools for recorded bags, offline (no rclpy; recording and playback, which start
ROS nodes, are in record_commands, and `snake render` with matplotlib in render_commands)."""
from __future__ import annotations

import argparse

from snake_bag import BagError
from snake_bag.core.info import bag_info, format_info
from snake_bag.core.recover import recover

from .common import CommandError, emit_json


def register(sub: argparse._SubParsersAction) -> None:
    """Add `snake bag info|recover` to the `snake` subcommands."""
    p = sub.add_parser("bag", help="bag tools: info, recover")
    bag_sub = p.add_subparsers(dest="bag_command", required=True, metavar="COMMAND", parser_class=type(p))
    q = bag_sub.add_parser("info", help="topics, types, counts, duration, QoS and size of a bag")
    q.add_argument("bag")
    q.add_argument("--json", action="store_true")
    q.set_defaults(run=run_info)
    q = bag_sub.add_parser("recover", help="repair a bag whose recorder was killed (rebuild summary and metadata)")
    q.add_argument("bag")
    q.add_argument("--no-backup", action="store_true", help="do not keep the damaged file as <file>.damaged")
    q.add_argument("--json", action="store_true")
    q.set_defaults(run=run_recover)


def run_info(args: argparse.Namespace) -> int:
    """`snake bag info`: print a bag's topics, counts, duration, QoS and size (text or --json)."""
    try:
        info = bag_info(args.bag)
    except BagError as exc:
        raise CommandError(str(exc)) from None
    if args.json:
        emit_json(info)
    else:
        print(format_info(info))
    return 0


def run_recover(args: argparse.Namespace) -> int:
    """`snake bag recover`: repair an unfinished bag and print what each file kept."""
    try:
        report = recover(args.bag, keep_backup=not args.no_backup)
    except BagError as exc:
        raise CommandError(str(exc)) from None
    if args.json:
        emit_json(report.to_dict())
        return 0
    for f in report.files:
        if f.intact:
            state = "intact"
        elif f.lost is not None:   # a finished file with damaged chunks: every chunk that passes its CRC kept
            state = f"salvaged, {f.lost} lost; {f.error}"
        else:
            state = f"recovered (scan stopped: {f.error or 'end of file'})"
        backup = f"; damaged original kept as {f.backup}" if f.backup else ""
        print(f"{f.path}: {f.messages} messages, {state}{backup}")
    print(f"{report.folder}: metadata.yaml rebuilt, {report.messages} messages")
    return 0
