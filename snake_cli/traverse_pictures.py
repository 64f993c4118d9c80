"""The pictures of a `snake traverse` run: run.gif, frames.png (Fig. 2 style strip) and plot.png, from
the bag or the in-process recording."""
from __future__ import annotations

import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np

from snake_bag import BagError
from snake_bag.core.animation import render_animation, render_strip
from snake_bag.core.plot import baseline_lines, render_plot
from snake_bag.core.run import ActionSpan, Box, Run, load_run
from snake_planner_node.core.traverse import Recording
from snake_sim_node.core.spec import WorldSpec


MAX_FRAMES = 150


# --- pictures -------------------------------------------------------------------------------------------
def _render(out: Path, bag: Path | None, recording: Recording | None, spec: WorldSpec, plan: dict[str, Any], tier: int,
            baselines: dict[str, Any], cancel: threading.Event | None = None) -> list[str]:
    """run.gif, frames.png (Fig. 2 style strip) and plot.png (with the tier starts and the baselines), from
    the bag or the in-process recording; a set `cancel` stops after the picture in progress (those made
    are returned)."""
    try:
        if bag is not None:
            run = load_run(bag)
        else:
            times = np.asarray(recording.times) - recording.times[0]
            run = Run(times=times, positions=np.asarray(recording.positions),
                      boxes=[Box(r.x, r.y, r.height / 2, r.size_x, r.size_y, r.height, r.yaw) for r in spec.terrain.rocks],
                      joint_times=times, joint_angles=np.asarray(recording.joint_angles))
            ids = plan["actions"][: len(plan["executed"])]
            run.actions = ActionSpan.sequence(ids, plan["names"][: len(ids)], [spec.actions[i].duration for i in ids])
    except BagError as exc:
        sys.stderr.write(f"snake traverse: no pictures: {exc}\n")
        return []
    # At most MAX_FRAMES frames in the GIF, whatever the run's length, at a rate a viewer can follow.
    fps = float(min(10.0, MAX_FRAMES / max(run.times[-1], 1e-9)))
    pictures = [("run.gif", lambda path: render_animation(run, path, fps=max(fps, 0.1))),
                ("frames.png", lambda path: render_strip(run, path)),
                ("plot.png", lambda path: render_plot(run, path, tier=tier, baselines=baseline_lines(baselines)))]
    made = []
    for name, render in pictures:
        if cancel is not None and cancel.is_set():
            break
        render(out / name)
        made.append(str(out / name))
    return made
