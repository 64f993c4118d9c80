"""Animations and still strips of a recorded run, headless (matplotlib Agg): each frame a top view (x-y)
above a side view (y-z) of the body centres over the terrain, titled with the atomic action running
then; a GIF, or MP4 with imageio-ffmpeg, and a strip of stills like the paper's Fig. 2."""
from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure   # the object API: no pyplot state, no GUI backend to choose
from matplotlib.patches import Polygon, Rectangle

from snake_bag import BagError
from snake_bag.core.run import Run, action_at


def frame_indices(times: np.ndarray, fps: float) -> np.ndarray:
    """Pose indices sampled every 1/fps s of (sim) time; never more frames than poses (a bad stamp far in
    the future would otherwise ask for billions of frames)."""
    if times[-1] <= 0:
        return np.array([0])
    if times[-1] * fps + 1 > len(times):
        return np.arange(len(times))
    wanted = np.arange(0.0, times[-1] + 1e-9, 1.0 / fps)
    return np.unique(np.clip(np.searchsorted(times, wanted), 0, len(times) - 1))


class _Scene:
    """One figure (top view above side view) whose snake is moved frame by frame. Both views put the goal
    direction +y to the right on a shared axis: the top view is y right, x up (to scale), the side view y
    right, z up; the top view spans the whole field."""

    def __init__(self, run: Run, panels: int = 1, width: float = 6.0):
        self.run = run
        pos = run.positions
        pad = 0.15
        lo, hi = pos.reshape(-1, 3).min(0) - pad, pos.reshape(-1, 3).max(0) + pad
        if run.boxes:   # the whole field: every rock ahead of the snake, not only its path
            corners = np.vstack([b.corners() for b in run.boxes])
            lo[:2] = np.minimum(lo[:2], corners.min(0) - 0.05)
            hi[:2] = np.maximum(hi[:2], corners.max(0) + 0.05)
        hi[1] = max(hi[1], lo[1] + max(0.6, hi[0] - lo[0]))   # room ahead of the snake, even on flat ground
        zmax = max(hi[2], max((b.z + b.sz / 2 for b in run.boxes), default=0.0)) + 0.05
        # the top view keeps x and y to scale: its height follows the field's shape
        top_h = width * float(np.clip((hi[0] - lo[0]) / max(hi[1] - lo[1], 1e-6), 0.3, 1.5))
        side_h = width * 0.3
        self.fig = Figure(figsize=(width * panels, top_h + side_h + 1.2), dpi=80)
        FigureCanvasAgg(self.fig)
        grid = self.fig.add_gridspec(2, panels, height_ratios=[top_h, side_h])
        self.lines = []
        self.titles = []
        for k in range(panels):
            top = self.fig.add_subplot(grid[0, k])
            side = self.fig.add_subplot(grid[1, k])
            for b in run.boxes:
                top.add_patch(Polygon(b.corners()[:, ::-1], closed=True, color="0.6", alpha=0.6))
                # the side view looks along the snake (-x): lateral y to the right, height z up
                ys = b.corners()[:, 1]
                side.add_patch(Rectangle((ys.min(), b.z - b.sz / 2), ys.max() - ys.min(), b.sz, color="0.6", alpha=0.5))
            top.set_xlim(lo[1], hi[1]); top.set_ylim(lo[0], hi[0]); top.set_aspect("equal")
            top.set_xlabel("y (m), goal direction"); top.set_ylabel("x (m)")
            side.set_xlim(lo[1], hi[1]); side.set_ylim(min(0.0, lo[2]), zmax)
            side.set_xlabel("y (m)"); side.set_ylabel("z (m)")
            side.axhline(0.0, color="0.3", lw=0.8)
            (tl,) = top.plot([], [], "-o", color="tab:green", ms=5, lw=2)
            (th,) = top.plot([], [], "o", color="tab:red", ms=7)
            (sl,) = side.plot([], [], "o", color="tab:green", ms=4)
            self.lines.append((tl, th, sl))
            self.titles.append(top.set_title("t = 00.0 s\n00 sidewind_right_0", fontsize=10))
        self.fig.tight_layout()   # with a title of the longest kind in place, so that none is cut off

    def show(self, panel: int, index: int) -> None:
        p = self.run.positions[index]
        tl, th, sl = self.lines[panel]
        tl.set_data(p[:, 1], p[:, 0])
        th.set_data([p[0, 1]], [p[0, 0]])       # body_0 is the head
        sl.set_data(p[:, 1], p[:, 2])
        t = self.run.times[index]
        action = action_at(self.run.actions, t)
        acts = self.run.actions
        what = (f"{action.id} {action.name}" if action else "" if not acts
                else "before the first action" if t < acts[0].start else "after the last action" if t >= acts[-1].end
                else "between actions (planning)")
        self.titles[panel].set_text(f"t = {t:.1f} s\n{what}")

    def image(self) -> np.ndarray:
        self.fig.canvas.draw()
        return np.asarray(self.fig.canvas.buffer_rgba())[:, :, :3].copy()


def render_animation(run: Run, out: Path, fps: float = 10.0) -> int:
    """Write a GIF or MP4 of the run; returns the number of frames."""
    scene = _Scene(run)
    indices = frame_indices(run.times, fps)
    if out.suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise BagError("writing .mp4 needs the optional package imageio-ffmpeg (pip install imageio-ffmpeg); "
                           "or render to .gif") from None
        with imageio.get_writer(out, fps=fps, macro_block_size=1) as writer:
            for i in indices:
                scene.show(0, i)
                writer.append_data(scene.image())
    else:
        frames = []
        for i in indices:
            scene.show(0, i)
            frames.append(scene.image())
        imageio.mimsave(out, frames, duration=1000.0 / fps, loop=0)
    return len(indices)


def render_strip(run: Run, out: Path, stills: int = 6) -> int:
    """A row of stills evenly spaced in time (the paper's Fig. 2 style) into one PNG."""
    if stills < 1:
        raise BagError("the number of stills must be at least 1")
    first = run.actions[0].start if run.actions else 0.0   # the stills show the actions, not the wait before them
    picks = np.unique(np.searchsorted(run.times, np.linspace(first, run.times[-1], stills)).clip(0, len(run.times) - 1))
    scene = _Scene(run, panels=len(picks), width=3.5)
    for k, i in enumerate(picks):
        scene.show(k, i)
    imageio.imwrite(out, scene.image())
    return len(picks)
