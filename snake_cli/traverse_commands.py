"""`snake traverse`: the main job. A rubble field crossed by the SVM-guided beam search in receding-horizon
mode, through the real ROS 2 graph (sim, executor, planner, recorder as processes) or in process
(`--no-ros`), leaving a run folder: the bag, run.gif, the Fig.-2-style strip, the plots and summary.json.
Beside the planner's result it measures its baselines on the same field for the same simulated time: the
open-loop sidewinding gait (always; best of its two directions) and, with `--compare random`, the same
search with a random ranker."""
from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import yaml

from snake_planner_node.core.names import RANKER_NAMES, REMOTE_BACKENDS, TREE_SEARCHES
from snake_planner_node.ros.traverse_client import TraverseClient, TraverseError
from snake_sim_node.core.node_params import node_parameters

from .common import (CommandError, default_model, duration, emit_json, non_negative_float, non_negative_int,
                     positive_float, positive_int)
from .search_commands import LiveLine, check_cost, check_ranker

TRAVERSE_DEPTH = 60   # the paper's traversal: 60 actions (the planner node's own default depth is one plan's)


def planner_defaults() -> dict[str, Any]:
    """planner_node's parameter defaults (config/snake_params.yaml): what `snake traverse` runs by default."""
    return {name: spec.default for name, spec in node_parameters("planner_node").items()}


def real_time_factor(text: str) -> float:
    """0 (as fast as possible) or a positive pace up to sim_node's limit (argparse type)."""
    value = non_negative_float(text)
    high = node_parameters("sim_node")["real_time_factor"].maximum
    if value > high:
        raise argparse.ArgumentTypeError(f"expected a number in [0, {high:g}], got {text!r}")
    return value
MAX_FRAMES = 150


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("traverse", help="the main job: cross a rubble field with the SVM-guided planner, through the ROS 2 graph",
                       description=__doc__)
    p.add_argument("--terrain", default="rubble", help="terrain of config/terrains.yaml (default: rubble)")
    p.add_argument("--seed", type=non_negative_int, default=None, help="terrain seed (default: a new one, printed)")
    node = planner_defaults()   # the graph's planner: its parameter defaults are this command's
    p.add_argument("--search", default=node["algorithm"], choices=TREE_SEARCHES,
                   help=f"search (default: {node['algorithm']}, planner_node's algorithm)")
    p.add_argument("--depth", type=positive_int, default=TRAVERSE_DEPTH, help=f"actions in all (default: {TRAVERSE_DEPTH}, the paper's)")
    p.add_argument("--tier", type=positive_int, default=node["tier"], help=f"tier depth: replanning period (default: {node['tier']})")
    p.add_argument("--beam", type=positive_int, default=node["beam"], help=f"K: actions kept per node (default: {node['beam']})")
    p.add_argument("--ranker", default=node["ranker"], choices=RANKER_NAMES, help=f"ranker (default: {node['ranker']})")
    p.add_argument("--explore", type=non_negative_int, default=node["explore"],
                   help=f"beam slots per node given to seeded random picks (default: {node['explore']})")
    p.add_argument("--model", default=None, help="SVM model file (default: the shipped models/default.npz)")
    p.add_argument("--workers", type=non_negative_int, default=node["workers"],
                   help=f"search workers (default: {node['workers']}; 0 = one per core)")
    p.add_argument("--backend", default=node["backend"], choices=REMOTE_BACKENDS, help=f"search backend (default: {node['backend']})")
    p.add_argument("--ray-address", default=None, help="Ray cluster address (with --backend ray)")
    p.add_argument("--open-loop", action="store_true", help="plan the whole depth once instead of replanning every tier")
    p.add_argument("--real-time-factor", type=real_time_factor, default=1.0,
                   help="simulator pace: 1.0 real time (default), 2.0 twice as fast, 0 as fast as possible")
    p.add_argument("--out", default=None, help="run folder (default: runs/traverse_<terrain>_<seed>_<time>)")
    p.add_argument("--no-ros", action="store_true", help="plan and execute in process, without the ROS 2 graph")
    p.add_argument("--no-render", action="store_true", help="skip the GIF, strip and plot")
    p.add_argument("--timeout", type=positive_float, default=1800.0, help="give up after this many seconds (default: 1800)")
    p.add_argument("--compare", action="append", choices=["random"], default=[],
                   help="also run the same search with a random ranker on the same field (as long again), "
                        "for summary.json and the plot; the open-loop gait baseline always runs")
    p.add_argument("--force", action="store_true",
                   help="run a search above config/planner.yaml cost_guard.max_simulations (refused otherwise)")
    p.add_argument("--json", action="store_true", help="print summary.json on stdout")
    from .node_commands import add_domain_option, add_foxglove_options
    add_domain_option(p)
    add_foxglove_options(p)
    p.set_defaults(run=run_traverse)


def _settings(args: argparse.Namespace, n_actions: int):
    """The traversal's search settings, resolved once against the field's action set (CommandError if bad)."""
    from snake_planner_node.core.search import SearchError, SearchSettings

    model = default_model(args.model, args.ranker)
    if model is not None and not Path(model).is_file():
        raise CommandError(f"no such model file: {model}")
    try:
        return SearchSettings.from_config(n_actions=n_actions, search=args.search, depth=args.depth, tier=args.tier,
                                          beam=args.beam, ranker=args.ranker, model=model, explore=args.explore,
                                          workers=args.workers, backend=args.backend, ray_address=args.ray_address)
    except SearchError as exc:
        raise CommandError(str(exc)) from None


def run_traverse(args: argparse.Namespace) -> int:
    from snake_sim_node.core.config import ConfigError
    from snake_sim_node.core.spec import WorldSpec

    if args.seed is None:
        args.seed = int.from_bytes(os.urandom(3), "big")
    try:
        spec = WorldSpec.load(args.terrain, args.seed)
    except ConfigError as exc:
        raise CommandError(str(exc)) from None
    settings = _settings(args, len(spec.actions))
    check_ranker(settings)   # e.g. a model for another action set: refused before the run folder is made
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d_%H%M%S")
    out = Path(args.out or Path("runs") / f"traverse_{args.terrain}_{args.seed}_{stamp}")
    if out.exists() and any(out.iterdir()):
        raise CommandError(f"run folder {out} exists and is not empty")
    _, planning_s = check_cost("traverse", settings, args.force, searches=1 + len(set(args.compare)))
    executing_s = settings.depth * _mean_duration(spec) / args.real_time_factor if args.real_time_factor else 0.0
    estimate_s = planning_s + (executing_s if not args.no_ros else 0.0) + (0.0 if args.no_ros else GRAPH_STARTUP_S)
    if args.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)   # this process's DDS participant and every node's
    out.mkdir(parents=True, exist_ok=True)
    sys.stderr.write(f"snake traverse: {args.terrain} seed {args.seed}, {settings.search} depth {settings.depth} "
                     f"tier {settings.tier} beam {settings.beam} ranker {settings.ranker}"
                     f"{' (open loop)' if args.open_loop else ', receding horizon'}; run folder {out}\n"
                     f"snake traverse: estimated {duration(estimate_s)} in all"
                     + ("" if args.no_ros else f" (graph start-up ~{GRAPH_STARTUP_S:.0f} s, executing "
                                              f"{duration(executing_s)} at real-time factor {args.real_time_factor:g})")
                     + (", including the random-ranker comparison" if args.compare else "")
                     + f"; ROS domain {os.environ.get('ROS_DOMAIN_ID', '0')}\n")
    start = time.monotonic()
    line = ProgressLine(settings.depth, settings.tier, start, estimate_s)
    if args.no_ros:
        plan, start_mean_y, bag, run = _in_process(spec, settings, not args.open_loop, line)
    else:
        plan, start_mean_y, bag = _through_graph(args, settings, out, line)
        run = None
    line.close()
    from snake_planner_node.core.traverse import summarize

    baseline_start = time.monotonic()
    baselines = measure_baselines(spec, settings, plan, not args.open_loop, args.compare)
    baseline_s = time.monotonic() - baseline_start   # not part of the traversal's wall time (each has its own)
    files = [] if args.no_render else _render(out, bag, run, spec, plan, settings.tier, baselines)
    summary = summarize(plan, args.terrain, args.seed, start_mean_y, time.monotonic() - start - baseline_s,
                        str(bag) if bag else None, files, "in-process" if args.no_ros else "ros2-graph")
    summary["baselines"] = baselines
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    (out / "plan.json").write_text(json.dumps(plan, indent=2, allow_nan=False) + "\n")
    if args.json:
        emit_json(summary)
    else:
        print_summary(summary, out)
    return 0 if summary["state"] == "done" else 1


def print_summary(s: dict[str, Any], out: Path) -> None:
    fidelity = s["fidelity"]["final_relative_error"]
    print(f"{s['terrain']} seed {s['seed']}: {s['state']}{' (' + s['reason'] + ')' if s['reason'] else ''}; "
          f"{s['actions_executed']} of {s['settings'].get('depth')} actions executed ({s['mode']})")
    print(f"lateral distance {s['lateral_distance_m']:+.3f} m, y_min {s['y_min']:+.3f} m, reward {s['reward']:+.4f}, "
          f"c_pairwise {s['c_pairwise']:.2f} rad")
    print(f"{s['evaluations']:,} simulations evaluated, {s['replans']} replans; planning {s['planning_time_s']:.1f} s, "
          f"wall {s['wall_time_s']:.1f} s")
    if fidelity is not None:
        print(f"predicted vs executed reward {s['predicted_reward']:+.4f} / {s['executed_reward']:+.4f} "
              f"(relative error {100 * fidelity:.1f} %)")
    for b in s.get("baselines", {}).values():
        print(f"baseline {b['label']}, same field, {b['sim_time_s']:.1f} s simulated: y_min {b['y_min']:+.3f} m, "
              f"reward {b['reward']:+.4f}{' (' + b['note'] + ')' if b.get('note') else ''}")
    print(f"run folder {out}: " + ", ".join(Path(f).name for f in ["summary.json", *s["files"]] + ([s["bag"]] if s["bag"] else [])))


GRAPH_STARTUP_S = 30.0   # starting the four node processes and their discovery (loaded 2-core machine)


def _mean_duration(spec) -> float:
    return sum(a.duration for a in spec.actions.actions) / len(spec.actions.actions)


class ProgressLine:
    """The live line on stderr (common.LiveLine: in place on a terminal, every few seconds in a log): tier,
    actions done, y_min, reward, elapsed and ETA (the up-front estimate until the first action is done)."""

    def __init__(self, total: int, tier: int, start: float, estimate_s: float = 0.0):
        self.total, self.tier, self.start, self.estimate_s = total, tier, start, estimate_s
        self.plan: dict[str, Any] = {}
        self.state = "starting"
        self.line = LiveLine(self.text)

    def update(self, plan: dict[str, Any], state: str = "executing") -> None:
        self.plan, self.state = plan, state or self.state
        self.line.update()

    def text(self) -> str:
        executed = list(self.plan.get("executed", []))
        done = len(executed)
        last = executed[-1] if done else {"y_min": 0.0, "reward": 0.0}
        elapsed = time.monotonic() - self.start
        eta = (duration(elapsed / done * (self.total - done)) if done
               else "~" + duration(max(self.estimate_s - elapsed, 0.0)) if self.estimate_s else "?")
        tiers = -(-self.total // self.tier)
        return (f"[{self.state}] tier {min(done // self.tier + 1, tiers)}/{tiers}  "
                f"actions {done}/{self.total}  y_min {last['y_min']:+.3f} m  reward {last['reward']:+.4f}  "
                f"elapsed {duration(elapsed)}  ETA {eta}")

    def close(self) -> None:
        self.line.close()


# --- baselines ------------------------------------------------------------------------------------------
GAIT_LABEL = "open-loop sidewinding gait"
RANDOM_LABEL = "beam, random ranker"


def gait_baseline(spec, actions: int) -> dict[str, Any]:
    """The open-loop sidewinding gait (search/gait.run_gait, as bench/learning.py's scoreboard runs it) on
    `spec` for the simulated time of `actions` atomic actions, in both directions; the better one."""
    import dataclasses

    from snake_planner_node.core.search import SearchSettings, plan

    gait = SearchSettings.from_config(search="gait", depth=actions, n_actions=len(spec.actions))
    runs = {}
    for direction in (-1, 1):
        extra = {**gait.extra, "gait_baseline": {**gait.extra["gait_baseline"], "direction": direction}}
        runs[direction] = plan(spec, dataclasses.replace(gait, extra=extra))
    best = max(runs, key=lambda d: runs[d].y_min)
    r = runs[best]
    return {"label": GAIT_LABEL, "direction": best, "y_min_by_direction": {str(d): runs[d].y_min for d in runs},
            "y_min": r.y_min, "reward": r.reward, "c_pairwise": r.steps[-1]["c_pairwise"] if r.steps else 0.0,
            "sim_time_s": r.sim_time_s, "step_s": r.sim_time_s / max(len(r.steps), 1),
            "wall_time_s": sum(x.wall_time_s for x in runs.values()), "evaluations": 0, "steps": r.steps}


def random_baseline(spec, settings, receding: bool) -> dict[str, Any]:
    """The same search with the random ranker (settings.ranker_seed), planned and executed in process
    (the clone is exact, so this is what the graph would execute, within millimetres)."""
    import dataclasses

    from snake_planner_node.core.search import Planner
    from snake_planner_node.core.traverse import traverse_in_process

    start = time.monotonic()
    random_settings = dataclasses.replace(settings, ranker="random", model=None)
    with Planner.for_settings(random_settings) as planner:
        plan, recording = traverse_in_process(spec, random_settings, planner, receding)
    steps = [{"y_min": e.metrics.y_min, "reward": e.metrics.reward, "c_pairwise": e.metrics.c_pairwise}
             for e in plan.executed]
    last = steps[-1] if steps else {"y_min": 0.0, "reward": 0.0, "c_pairwise": 0.0}
    return {"label": RANDOM_LABEL, "ranker_seed": settings.ranker_seed, **last,
            "sim_time_s": float(recording.times[-1] - recording.times[0]),
            "step_s": _mean_duration(spec), "wall_time_s": time.monotonic() - start,
            "evaluations": plan.evaluations, "planning_time_s": plan.search_wall_time_s, "steps": steps}


def measure_baselines(spec, settings, plan: dict[str, Any], receding: bool, compare: list[str]) -> dict[str, Any]:
    """summary.json `baselines`: the gait for the simulated time the planner executed; with --compare random
    the random-ranked search when the traversal ran to its end (skipped after Ctrl-C, with a note)."""
    executed = len(plan.get("executed", []))
    out: dict[str, Any] = {}
    if executed:
        sys.stderr.write(f"snake traverse: baseline: the {GAIT_LABEL} for {executed} actions' time, both directions\n")
        out["gait"] = gait_baseline(spec, executed)
    if "random" in compare:
        if plan.get("state") == "done" and executed == settings.depth and settings.ranker != "random":
            sys.stderr.write("snake traverse: baseline: the same search with a random ranker (in process)\n")
            out["random"] = random_baseline(spec, settings, receding)
        else:
            why = "the planner already ranks at random" if settings.ranker == "random" else "the traversal did not finish"
            out["random"] = {"label": RANDOM_LABEL, "skipped": why}
    return out


# --- in process -----------------------------------------------------------------------------------------
def _in_process(spec, settings, receding: bool, line: ProgressLine):
    from snake_planner_node.core.search import Planner
    from snake_planner_node.core.traverse import traverse_in_process

    cancel = threading.Event()
    with Planner.for_settings(settings) as planner:
        try:
            plan, recording = traverse_in_process(spec, settings, planner, receding, progress=line.update, cancel=cancel)
        except KeyboardInterrupt:
            raise CommandError("interrupted") from None
    import numpy as np
    start_mean_y = float(np.mean(recording.positions[0][:, 1]))
    return plan.to_dict(), start_mean_y, None, recording   # the plan's JSON, as the graph publishes it


# --- through the ROS 2 graph ----------------------------------------------------------------------------
def _params_file(args: argparse.Namespace, settings, out: Path) -> Path:
    """This run's parameter file (kept in the run folder): the package's, with the run's settings."""
    from .node_commands import default_params

    params = yaml.safe_load(Path(default_params()).read_text())
    sim = params["/snake/sim_node"]["ros__parameters"]
    sim.update(terrain=args.terrain, seed=args.seed, real_time_factor=float(args.real_time_factor))
    planner = params["/snake/planner_node"]["ros__parameters"]
    # The node's parameters are options (the node resolves them itself): the tier and beam asked for, not the
    # resolved ones (an exhaustive search's tier is its depth, out of the tier parameter's range).
    planner.update(algorithm=settings.search, depth=settings.depth, tier=args.tier, beam=args.beam,
                   ranker=settings.ranker, model=settings.model or "", explore=settings.explore,
                   workers=settings.workers,
                   backend=settings.backend, receding_horizon=not args.open_loop)
    path = out / "params.yaml"
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    return path


def _through_graph(args: argparse.Namespace, settings, out: Path, line: ProgressLine):
    import subprocess

    from .node_commands import child_options, launch_commands, stop_processes

    params = _params_file(args, settings, out)
    bag = out / "bag"
    launch = argparse.Namespace(params=str(params), ros_args=[], bag=str(bag), no_record=False,
                                nodes="sim_node,executor_node,planner_node",
                                foxglove=getattr(args, "foxglove", False), foxglove_port=getattr(args, "foxglove_port", 8765))
    from snake_sim_node.ros import ros_interface as ri

    procs: list[tuple[str, subprocess.Popen]] = []
    logs = []
    plan: dict[str, Any] = {"state": "failed", "reason": "the graph did not start", "executed": [], "actions": []}
    start_mean_y = 0.0
    ri.interrupt_on_signals()   # Ctrl-C / SIGTERM: one KeyboardInterrupt, then a clean stop and a partial summary
    try:
        for name, argv in launch_commands(launch):
            log = open(out / f"{name}.log", "w")
            logs.append(log)
            procs.append((name, subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, **child_options())))
            if name == "foxglove_node":
                sys.stderr.write(f"snake traverse: live view on ws://127.0.0.1:{launch.foxglove_port} "
                                 "(Foxglove: Open connection > Foxglove WebSocket; layout docs/foxglove_layout.json)\n")
        plan, start_mean_y = _drive(procs, args.timeout, line)
    except KeyboardInterrupt:
        sys.stderr.write("\nsnake traverse: interrupted while the graph started: stopping it\n")
        plan = {"state": "cancelled", "reason": "interrupted (Ctrl-C) before the plan started", "executed": [], "actions": []}
    finally:
        codes = stop_processes(procs, 15.0)
        for log in logs:
            log.close()
    line.close()   # the live line ends before anything else is written on stderr
    sys.stderr.write("snake traverse: graph stopped (" + ", ".join(f"{n} {c}" for n, c in codes.items()) + ")\n")
    _ensure_readable(bag)
    return plan, start_mean_y, bag


def _ensure_readable(bag: Path) -> None:
    """A recorder that did not close its bag (killed) leaves it to `snake bag recover`: do that here."""
    from snake_bag import BagError
    from snake_bag.core.reader import BagReader

    try:
        with BagReader(bag):
            return
    except BagError:
        from snake_bag.core.recover import recover
        recover(bag)


def _drive(procs, timeout: float, line: ProgressLine) -> tuple[dict[str, Any], float]:
    """Run the plan through the graph with the traversal client; Ctrl-C cancels it (a partial plan)."""
    try:
        with TraverseClient(procs, line.update) as client:
            try:
                return client.run(timeout)
            except KeyboardInterrupt:   # Ctrl-C or SIGTERM (once; later ones are ignored while we stop)
                sys.stderr.write("\nsnake traverse: interrupted: cancelling the plan and stopping the graph\n")
                return client.cancel(), client.start_mean_y
    except TraverseError as exc:
        raise CommandError(str(exc)) from None


# --- pictures -------------------------------------------------------------------------------------------
def _render(out: Path, bag: Path | None, recording, spec, plan: dict[str, Any], tier: int,
            baselines: dict[str, Any]) -> list[str]:
    """run.gif, frames.png (Fig. 2 style strip) and plot.png (with the tier starts and the baselines), from
    the bag or the in-process recording."""
    import numpy as np

    from snake_bag import BagError
    from snake_bag.core.render import (ActionSpan, Box, Run, baseline_lines, load_run, render_animation, render_plot,
                                  render_strip)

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
    render_animation(run, out / "run.gif", fps=max(fps, 0.1))
    render_strip(run, out / "frames.png")
    render_plot(run, out / "plot.png", tier=tier, baselines=baseline_lines(baselines))
    return [str(out / name) for name in ("run.gif", "frames.png", "plot.png")]
