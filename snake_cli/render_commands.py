"""`snake render`: pictures of a recorded run (animation, still strip, plot), offline (matplotlib, no rclpy)."""
from __future__ import annotations

import argparse

from .common import positive_float


def register(sub: argparse._SubParsersAction) -> None:
    """Add `snake render` to the `snake` subcommands."""
    p = sub.add_parser("render", help="pictures of a recorded run: animation, still strip, plots")
    p.add_argument("bag", help="bag folder (or .mcap file)")
    p.add_argument("-o", "--output", default=None, help="run.gif, run.mp4 (animation) or frames.png (still strip); "
                   "default (without --plot): run.gif beside the bag folder")
    p.add_argument("--plot", nargs="?", const="", default=None, metavar="PNG",
                   help="plot y_min, reward and c_pairwise over time into PNG (or into -o FILE; default: plot.png beside the bag folder)")
    p.add_argument("--fps", type=positive_float, default=10.0, help="animation frames per second of sim time (default 10)")
    p.add_argument("--stills", type=int, default=6, help="number of stills in a strip (default 6)")
    p.add_argument("--json", action="store_true", help="print what was written as JSON")
    p.set_defaults(run="snake_cli.render_run:run_render")   # matplotlib: imported once the arguments are good
