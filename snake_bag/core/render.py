"""Pictures of a recorded run, headless (matplotlib Agg): the `snake render` command, which writes an
animation (GIF, or MP4 with imageio-ffmpeg) or a strip of stills (animation.py) and a plot of y_min,
reward and c_pairwise over simulated time (plot.py) from a bag (run.py loads it)."""
from __future__ import annotations

from pathlib import Path

from snake_bag import BagError
from snake_bag.core.animation import render_animation, render_strip
from snake_bag.core.plot import render_plot, run_folder_plot_options
from snake_bag.core.run import load_run


MIN_FPS, MAX_FPS = 0.01, 100.0   # a GIF frame lasts at most 655.35 s and at least 10 ms


def render_command(bag: Path, output: str | None, plot: str | None, fps: float = 10.0, stills: int = 6) -> list[str]:
    """`snake render`: the animation or strip named by `output` and/or the plot; returns the files written.
    Every argument is checked before anything is drawn, and each file is written under a temporary name and
    renamed when complete: a failed command leaves nothing behind."""
    if not (MIN_FPS <= fps <= MAX_FPS):   # also refuses NaN
        raise BagError(f"--fps must be between {MIN_FPS:g} and {MAX_FPS:g} frames per second, got {fps:g}")
    if stills < 1:
        raise BagError("the number of stills must be at least 1")
    folder = bag if bag.is_dir() else bag.parent
    beside = folder.parent   # the defaults go beside the bag folder (a run folder's layout), never into it
    if output is None and plot is None:
        output = str(beside / "run.gif")
    if plot == "" and output is not None:   # `--plot -o FILE`: the plot goes where -o says
        plot, output = output, None
    jobs = []
    if output is not None:
        out = Path(output)
        suffix = out.suffix.lower()
        if suffix not in (".gif", ".mp4", ".png"):
            raise BagError(f"{out}: output must end in .gif, .mp4 (animation) or .png (still strip)")
        jobs.append((out, "strip" if suffix == ".png" else "animation"))
    if plot is not None:
        out = Path(plot) if plot else beside / "plot.png"
        if out.suffix.lower() != ".png":
            raise BagError(f"{out}: the plot is written as .png")
        jobs.append((out, "plot"))
    for out, _ in jobs:
        if not out.parent.is_dir():   # never create folders on the user's behalf (a typo would land under /)
            raise BagError(f"{out}: the folder {out.parent} does not exist")
    run = load_run(bag)
    written: list[str] = []
    for out, kind in jobs:
        partial = out.with_name(f".{out.stem}.partial{out.suffix}")
        try:
            if kind == "strip":
                render_strip(run, partial, stills)
            elif kind == "animation":
                render_animation(run, partial, fps)
            else:
                render_plot(run, partial, **run_folder_plot_options(folder))
            partial.replace(out)
        except BaseException:
            partial.unlink(missing_ok=True)
            for done in written:   # all or nothing
                Path(done).unlink(missing_ok=True)
            raise
        written.append(str(out))
    return written
