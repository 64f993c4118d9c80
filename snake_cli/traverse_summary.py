"""The summary of a `snake traverse` run: summary.json (the plan's summary, the baselines, the nodes' exit
codes, where a Ctrl-C interrupted it) and its reading on stdout."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from snake_planner_node.core.traverse import RobotSetup, summarize

from .traverse_progress import INTERRUPTED, Outcome


def _summary(args: argparse.Namespace, outcome: Outcome, wall_time_s: float,
             setup: RobotSetup | None = None) -> dict[str, Any]:
    """summary.json: the plan's summary, the baselines, the nodes' exit codes and, after a Ctrl-C once the
    plan had ended, where it was interrupted (the reason says so too)."""
    summary = summarize(outcome.plan, args.terrain, args.seed, outcome.start_mean_y, wall_time_s,
                        str(outcome.bag) if outcome.bag else None, outcome.files,
                        "in-process" if args.no_ros else "ros2-graph", robot=setup,
                        late_commands=outcome.late_commands)
    summary["baselines"] = outcome.baselines
    summary["nodes"] = outcome.nodes
    summary["interrupted"] = outcome.interrupted
    if outcome.interrupted not in (None, "plan", "start-up"):   # (a cancelled plan's reason says so itself)
        done = [name for name, b in outcome.baselines.items() if "skipped" not in b]
        where = (f"{INTERRUPTED} during the {outcome.interrupted}, after the plan ended "
                 f"(baselines done: {', '.join(done) or 'none'})")
        summary["reason"] = f"{summary['reason']}; {where}" if summary["reason"] else where
    failed = outcome.failed_nodes()
    if failed:
        nodes = ", ".join(f"{name} {code}" for name, code in failed.items())
        sys.stderr.write(f"snake traverse: error: node(s) did not exit 0: {nodes} (see their logs in the run folder)\n")
        why = f"node(s) did not exit 0: {nodes}"
        summary["reason"] = f"{summary['reason']}; {why}" if summary["reason"] else why
    return summary


def print_summary(s: dict[str, Any], out: Path) -> None:
    """The run's summary for a reader, on stdout (summary.json has it all)."""
    fidelity = s["fidelity"]["final_relative_error"]
    print(f"{s['terrain']} seed {s['seed']}: {s['state']}{' (' + s['reason'] + ')' if s['reason'] else ''}; "
          f"{s['actions_executed']} of {s['settings'].get('depth')} actions executed ({s['mode']})")
    print(f"lateral distance {s['lateral_distance_m']:+.3f} m, y_min {s['y_min']:+.3f} m, reward {s['reward']:+.4f}, "
          f"c_pairwise {s['c_pairwise']:.2f} rad")
    print(f"{s['evaluations']:,} simulations evaluated, {s['replans']} replans; planning {s['planning_time_s']:.1f} s, "
          f"wall {s['wall_time_s']:.1f} s")
    tiers = [f"{s[key]} {what}" for key, what in (("widened_tiers", "stalled tier(s) widened"),
             ("fallback_tiers", "tier(s) searched again without the backtrack rule")) if s.get(key)]
    if tiers:
        print(f"search: {', '.join(tiers)}")
    if fidelity is not None:
        worst = s["fidelity"]["max_relative_error"]
        print(f"predicted vs executed reward {s['predicted_reward']:+.4f} / {s['executed_reward']:+.4f} "
              f"(relative error {percent(fidelity)} at the end, {percent(worst)} at worst over "
              f"{s['actions_executed']} actions)")
    robot = s.get("robot") or {}
    if robot:
        late = robot.get("late_commands")
        print(f"robot: {robot['model']}; snapshots {robot['snapshots']}"
              + ("" if late is None else f"; {late} command(s) reached it late (their first set-points missed)"))
    prediction = s.get("prediction")
    if prediction and prediction.get("worst_error_m") is not None:
        final = prediction["final_error_m"]
        print(f"prediction error of the bodies: worst {1000 * prediction['worst_error_m']:.1f} mm, final "
              f"{'unmeasured' if final is None else f'{1000 * final:.1f} mm'} over {len(prediction['rounds'])} rounds; robot idle "
              f"{prediction['idle_s']:.1f} s between rounds"
              + (f"; planned while moving: {prediction['reused']} rounds reused, {prediction['replanned']} searched again"
                 if prediction["pipelined"] else ""))
    for b in s.get("baselines", {}).values():
        if "skipped" in b:
            print(f"baseline {b['label']}: skipped ({b['skipped']})")
            continue
        print(f"baseline {b['label']}, same field, {b['sim_time_s']:.1f} s simulated: y_min {b['y_min']:+.3f} m, "
              f"reward {b['reward']:+.4f}{' (' + b['note'] + ')' if b.get('note') else ''}")
    print(f"run folder {out}: " + ", ".join(Path(f).name for f in ["summary.json", *s["files"]] + ([s["bag"]] if s["bag"] else [])))


def percent(error: float | None) -> str:
    """A relative error in per cent that never reads 0.0 % when it is not zero."""
    if error is None:
        return "n/a"
    if error == 0:
        return "0 %"
    return f"{100 * error:.1f} %" if 100 * error >= 0.05 else f"{100 * error:.2g} %"
