"""`snake render`: pictures of a recorded run (animation, still strip, plot), offline (matplotlib, no rclpy)."""
from __future__ import annotations

import argparse
from pathlib import Path

from snake_bag import BagError
from snake_bag.core.render import render_command

from .common import CommandError, emit_json, positive_float


def register(sub: argparse._SubParsersAction) -> None:
    """Add `snake render` to the `snake` subcommands."""
    p = sub.add_parser("render", help="pictures of a recorded run: animation, still strip, plots")
    p.add_argument("bag", help="bag folder (or .mcap file)")
    p.add_argument("-o", "--output", default=None, help="run.gif, run.mp4 (animation) or frames.png (still strip)")
    p.add_argument("--plot", nargs="?", const="", default=None, metavar="PNG",
                   help="plot y_min, reward and c_pairwise over time into PNG (or into -o FILE; default: <bag>/plot.png)")
    p.add_argument("--fps", type=positive_float, default=10.0, help="animation frames per second of sim time (default 10)")
    p.add_argument("--stills", type=int, default=6, help="number of stills in a strip (default 6)")
    p.add_argument("--json", action="store_true", help="print what was written as JSON")
    p.set_defaults(run=run_render)


def run_render(args: argparse.Namespace) -> int:
    """`snake render`: draw the animation, stills or plot of a bag and print the files written."""
    try:
        written = render_command(Path(args.bag), args.output, args.plot, fps=args.fps, stills=args.stills)
    except BagError as exc:
        raise CommandError(str(exc)) from None
    if args.json:
        emit_json({"schema": "snake_atomic/render@1", "written": written})
    else:
        for path in written:
            print(path)
    return 0
