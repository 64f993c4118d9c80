"""Pictures of a recorded run, headless (matplotlib Agg): an animation (GIF, or MP4 with imageio-ffmpeg)
and a strip of stills like the paper's Fig. 2, each a top view (x-y) above a side view (y-z) of the 10
body centres (/snake/body_poses) over the terrain (the latched cube markers on /snake/terrain_markers), each
titled with the atomic action running then (/snake/action_status); and a plot of y_min (the lateral
displacement of any body), reward and c_pairwise over simulated time (/snake/joint_states,
snake_sim_node.core.reward), with the tier boundaries and, when given, the baselines' curves."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import imageio.v2 as imageio
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure   # the object API: no pyplot state, no GUI backend to choose
from matplotlib.patches import Polygon, Rectangle

from snake_bag import BagError
from snake_bag.core import markers
from snake_bag.core.reader import BagReader
from snake_sim_node.core import reward as rw

POSES_TOPIC = "/snake/body_poses"
JOINTS_TOPIC = "/snake/joint_states"
STATUS_TOPIC = "/snake/action_status"
CUBE = 1          # visualization_msgs/Marker CUBE
DELETEALL = 3
BODY_RADIUS = 0.025


@dataclass
class Box:
    """A terrain rock as the markers describe it: centre, size, yaw about z."""

    x: float
    y: float
    z: float
    sx: float
    sy: float
    sz: float
    yaw: float

    def corners(self) -> np.ndarray:
        """The (4, 2) x-y corners of the rock's footprint, counter-clockwise."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * [self.sx / 2, self.sy / 2]
        return local @ np.array([[c, s], [-s, c]]) + [self.x, self.y]


@dataclass
class Run:
    """What the pictures need from a bag."""

    times: np.ndarray                     # (n,) s since the first pose
    positions: np.ndarray                 # (n, bodies, 3)
    boxes: list[Box] = field(default_factory=list)
    joint_times: np.ndarray = field(default_factory=lambda: np.zeros(0))
    joint_angles: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    actions: list["ActionSpan"] = field(default_factory=list)   # executed atomic actions, in order


@dataclass
class ActionSpan:
    """One executed atomic action on the run's time axis (s since the first pose)."""

    start: float
    end: float
    id: int
    name: str

    @staticmethod
    def sequence(ids: list[int], names: list[str], durations: list[float], start: float = 0.0) -> list["ActionSpan"]:
        """Back-to-back actions from `start` (an in-process run: nothing happens between actions)."""
        spans, t = [], start
        for i, name, d in zip(ids, names, durations):
            spans.append(ActionSpan(t, t + d, int(i), name))
            t += d
        return spans


def action_at(actions: list[ActionSpan], t: float) -> ActionSpan | None:
    """The action running at time t (None between actions: resting or planning)."""
    for a in actions:
        if a.start <= t < a.end or (a is actions[-1] and abs(t - a.end) < 1e-9):
            return a
    return None


def action_spans(events: list[dict[str, Any]], t0: float) -> list[ActionSpan]:
    """Executed actions from the executor's action_status events (started ... done, `stamp` in clock time):
    a started action without its done event (the run was stopped) lasts until the last event."""
    spans: list[ActionSpan] = []
    open_: dict[str, Any] | None = None
    last = t0
    for e in events:
        last = max(last, float(e.get("stamp", last)))
        if e.get("event") == "started":
            open_ = e
        elif e.get("event") == "done" and open_ is not None and open_.get("id") == e.get("id"):
            spans.append(ActionSpan(float(open_["stamp"]) - t0, float(e["stamp"]) - t0, int(e["id"]), str(e.get("name", ""))))
            open_ = None
    if open_ is not None:
        spans.append(ActionSpan(float(open_["stamp"]) - t0, last - t0, int(open_["id"]), str(open_.get("name", ""))))
    return spans


def _stamp(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def stamped(stamps: list[int], log_times: list[int]) -> tuple[list[int], list[int]]:
    """(times in ns, kept indices) of messages: their header stamps (sim time under /clock); a message
    stamped 0 (published before the first /clock) is dropped when the others carry stamps, and a bag
    without any stamps falls back to the recorder's log times. Mixing the two would put one message
    decades after the rest (log times are wall-clock)."""
    if any(stamps):
        keep = [i for i, ns in enumerate(stamps) if ns > 0]
        return [stamps[i] for i in keep], keep
    return list(log_times), list(range(len(log_times)))


def _yaw(q: Any) -> float:
    return float(np.arctan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z)))


def load_run(path: Path) -> Run:
    """Body poses, terrain boxes and joint angles of a bag (times from the message stamps, i.e. sim time)."""
    with BagReader(path) as reader:
        if POSES_TOPIC not in reader.topics or not reader.topics[POSES_TOPIC].count:
            raise BagError(f"{path}: no {POSES_TOPIC} messages to render")
        stamps, logs, frames = [], [], []
        for msg, pa in reader.decoded([POSES_TOPIC]):
            if not pa.poses:
                continue
            stamps.append(_stamp(pa.header))
            logs.append(msg.log_time)
            frames.append([[p.position.x, p.position.y, p.position.z] for p in pa.poses])
        stamps, keep = stamped(stamps, logs)
        frames = [frames[i] for i in keep]
        if not frames or len({len(f) for f in frames}) != 1:
            raise BagError(f"{path}: {POSES_TOPIC} messages are empty or change their number of bodies")
        boxes: dict[tuple[str, int], Box] = {}
        for _msg, array in markers.terrain_messages(reader):   # a pre-split bag's terrain too
            for m in array.markers:
                if m.action == DELETEALL:
                    boxes = {k: b for k, b in boxes.items() if k[0] != m.ns}
                elif m.type == CUBE:
                    p, s = m.pose.position, m.scale
                    if p.z + s.z / 2 <= 1e-6:
                        continue    # the ground slab (top at z = 0): the views draw the ground themselves
                    boxes[(m.ns, m.id)] = Box(p.x, p.y, p.z, s.x, s.y, s.z, _yaw(m.pose.orientation))
        jt, jl, ja = [], [], []
        if JOINTS_TOPIC in reader.topics:
            for msg, js in reader.decoded([JOINTS_TOPIC]):
                if len(js.position):
                    jt.append(_stamp(js.header))
                    jl.append(msg.log_time)
                    ja.append(list(js.position))
        jt, keep = stamped(jt, jl)
        ja = [ja[i] for i in keep]
        events = []
        if STATUS_TOPIC in reader.topics:
            for _msg, status in reader.decoded([STATUS_TOPIC]):
                try:
                    event = json.loads(status.data)
                except ValueError:
                    continue     # a foreign payload on the topic: not an action of this run
                if isinstance(event, dict) and event.get("event") in ("started", "done") and "stamp" in event:
                    events.append(event)
    order = np.argsort(stamps, kind="stable")
    t0 = stamps[order[0]]
    run = Run(times=(np.asarray(stamps)[order] - t0) / 1e9, positions=np.asarray(frames, dtype=float)[order],
              boxes=list(boxes.values()), actions=action_spans(events, t0 / 1e9))
    if ja and len({len(a) for a in ja}) == 1:
        run.joint_times = (np.asarray(jt) - t0) / 1e9
        run.joint_angles = np.asarray(ja, dtype=float)
    return run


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


def run_metrics(run: Run, settings: rw.RewardSettings | None = None) -> dict[str, np.ndarray]:
    """y_min (per pose), c_pairwise and reward (per joint state, with y_min at that time) over time; the reward
    of `settings` (default: config/reward.yaml)."""
    settings = settings or rw.RewardSettings.load()
    start = run.positions[0]
    # the smallest lateral displacement over the bodies, from their first recorded positions (as World.metrics)
    ymin = np.array([rw.y_min(p, start) for p in run.positions])
    out = {"t": run.times, "y_min": ymin}
    if run.joint_angles.size:
        cost = np.array([rw.c_pairwise(a) for a in run.joint_angles])
        y_at = np.interp(run.joint_times, run.times, ymin)
        out.update(t_joints=run.joint_times, c_pairwise=cost,
                   reward=np.array([rw.reward(y, c, settings.c_des, settings.form) for y, c in zip(y_at, cost)]))
    return out


def render_plot(run: Run, out: Path, tier: int | None = None, baselines: dict[str, dict[str, Any]] | None = None) -> None:
    """Three panels over simulated time: y_min, reward R, c_pairwise. `tier`: a dotted line at the start
    of every tier of `tier` executed actions. `baselines`: label -> {"step_s": seconds per step, "y_min":
    [...], "reward": [...], "c_pairwise": [...]} (after each step), drawn from the first action's start."""
    reward = rw.RewardSettings.load()
    m = run_metrics(run, reward)
    fig = Figure(figsize=(8, 7.5), dpi=90)
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True)
    label = "planner (executed)" if run.actions else "run"
    axes[0].plot(m["t"], m["y_min"], color="tab:green", label=label)
    axes[0].set_ylabel("y_min (m)")
    axes[0].set_title("y_min: the smallest lateral (+y) displacement of any body (m)")
    if "c_pairwise" in m:
        axes[1].plot(m["t_joints"], m["reward"], color="tab:blue", label=label)
        axes[2].plot(m["t_joints"], m["c_pairwise"], color="tab:orange", label=label)
    else:
        for ax in axes[1:]:
            ax.text(0.5, 0.5, f"no {JOINTS_TOPIC} in the bag", ha="center", va="center", transform=ax.transAxes)
    excess = "max(0, c_pairwise - c_des)" if reward.form == "hinge" else "(c_pairwise - c_des)"
    axes[1].set_title(f"reward R = y_min exp(-{excess}), c_des {reward.c_des:g}: the search's objective")
    axes[1].set_ylabel("reward R")
    axes[2].set_title("c_pairwise: sum of |pitch| + |yaw| over the joints (rad), the bending cost")
    axes[2].set_ylabel("c_pairwise (rad)"); axes[2].set_xlabel("simulated time (s)")
    origin = run.actions[0].start if run.actions else 0.0
    styles = ["--", ":", "-."]
    for k, (name, line) in enumerate((baselines or {}).items()):
        step = float(line["step_s"])
        t = origin + step * np.arange(0, len(line["y_min"]) + 1)
        for ax, key in zip(axes, ("y_min", "reward", "c_pairwise")):
            if line.get(key):   # after each step; y_min and R start at 0, c_pairwise is known after the first step
                ts, ys = (t, [0.0, *line[key]]) if key != "c_pairwise" else (t[1:], line[key])
                ax.plot(ts, ys, styles[k % len(styles)], color=f"C{k + 4}", lw=1.5, label=name)
    if tier and run.actions:
        for i in range(0, len(run.actions), tier):
            for ax in axes:
                ax.axvline(run.actions[i].start, color="0.5", lw=0.8, ls=":",
                           label="tier start" if (i == 0 and ax is axes[0]) else None)
    for ax in axes:
        ax.grid(alpha=0.3)
    if baselines or (tier and run.actions):
        axes[0].legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(out)


def run_folder_plot_options(bag_folder: Path) -> dict[str, Any]:
    """The tier depth and baselines of a `snake traverse` run folder (its summary.json beside bag/), so that
    `snake render --plot` redraws the traverse's plot; {} for any other bag."""
    summary = bag_folder.parent / "summary.json"
    try:
        data = json.loads(summary.read_text())
        return {"tier": int(data["settings"]["tier"]), "baselines": baseline_lines(data.get("baselines") or {})}
    except (OSError, ValueError, KeyError, TypeError):
        return {}


def baseline_lines(baselines: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """summary.json `baselines` -> render_plot's lines (label -> step_s and per-step metrics)."""
    lines = {}
    for b in baselines.values():
        if isinstance(b, dict) and b.get("steps"):
            lines[b["label"]] = {"step_s": b["step_s"], **{k: [s[k] for s in b["steps"]] for k in ("y_min", "reward", "c_pairwise")}}
    return lines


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
    if output is None and plot is None:
        output = str(folder / "run.gif")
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
        out = Path(plot) if plot else folder / "plot.png"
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
