"""The plot of a recorded run: y_min (the lateral displacement of any body), reward and c_pairwise over
simulated time (/snake/joint_states, snake_sim_node.core.reward), with the tier boundaries and, when
given, the baselines' curves."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure   # the object API: no pyplot state, no GUI backend to choose

from snake_sim_node.core import reward as rw
from snake_bag.core.run import JOINTS_TOPIC, Run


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
