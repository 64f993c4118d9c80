"""`snake render`, run once its arguments are parsed (render_commands registers it): matplotlib and the bag
reader are imported only by a command that gets this far, so a bad argument is refused at once (issue 28)."""
from __future__ import annotations

import argparse
from pathlib import Path

from snake_bag import BagError
from snake_bag.core.render import render_command

from .common import CommandError, emit_json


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
