"""`snake traverse`: the main job. A rubble field crossed by the SVM-guided beam search in receding-horizon
mode, through the real ROS 2 graph (sim, executor, planner, recorder as processes) or in process
(`--no-ros`), leaving a run folder: the bag, run.gif, the Fig.-2-style strip, the plots and summary.json.
Beside the planner's result it measures its baselines on the same field for the same simulated time: the
open-loop sidewinding gait (always; best of its two directions) and, with `--compare random`, the same
search with a random ranker. Ctrl-C (or SIGTERM) at any point writes what is done so far (summary.json with
where it was interrupted, plan.json) and exits 1."""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from snake_bag import BagError
from snake_bag.core.reader import BagReader
from snake_bag.core.recover import recover
from snake_bag.core.render import (ActionSpan, Box, Run, baseline_lines, load_run, render_animation, render_plot,
                                   render_strip)
from snake_planner_node.core.names import RANKER_NAMES, REMOTE_BACKENDS, TREE_SEARCHES
from snake_planner_node.core.search import Planner, SearchError, SearchSettings, plan as search_plan
from snake_planner_node.core.traverse import Recording, summarize, traverse_in_process
from snake_planner_node.ros.traverse_client import TraverseClient, TraverseError
from snake_sim_node.core.config import ConfigError
from snake_sim_node.core.node_params import node_parameters
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.ros import shutdown

from .common import (CommandError, default_model, duration, emit_json, non_negative_float, non_negative_int,
                     positive_float, positive_int)
from .node_commands import (add_domain_option, add_foxglove_options, child_options, default_params, launch_commands,
                            stop_processes)
from .search_commands import LiveLine, check_cost, check_ranker

TRAVERSE_DEPTH = 60   # the paper's traversal: 60 actions (the planner node's own default depth is one plan's)
MAX_FRAMES = 150
GRAPH_STARTUP_S = 30.0   # starting the four node processes and their discovery (loaded 2-core machine)
INTERRUPTED = "interrupted (Ctrl-C)"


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


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `traverse` command to the `snake` parser."""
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
    add_domain_option(p)
    add_foxglove_options(p)
    p.set_defaults(run=run_traverse)


def _settings(args: argparse.Namespace, n_actions: int) -> SearchSettings:
    """The traversal's search settings, resolved once against the field's action set (CommandError if bad)."""
    model = default_model(args.model, args.ranker)
    if model is not None and not Path(model).is_file():
        raise CommandError(f"no such model file: {model}")
    try:
        return SearchSettings.from_config(n_actions=n_actions, search=args.search, depth=args.depth, tier=args.tier,
                                          beam=args.beam, ranker=args.ranker, model=model, explore=args.explore,
                                          workers=args.workers, backend=args.backend, ray_address=args.ray_address)
    except SearchError as exc:
        raise CommandError(str(exc)) from None


@dataclass
class Outcome:
    """What a traversal has so far (kept when Ctrl-C ends it early): the plan's JSON, the start position, the
    bag or the in-process recording, the graph's node exit codes, the baselines and pictures done, and the
    stage a Ctrl-C interrupted after the plan ended (None when none did)."""

    plan: dict[str, Any] = field(default_factory=lambda: {"state": "failed", "reason": "the plan did not start",
                                                           "executed": [], "actions": []})
    start_mean_y: float = 0.0
    bag: Path | None = None
    recording: Recording | None = None
    nodes: dict[str, int] = field(default_factory=dict)
    baselines: dict[str, Any] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)
    interrupted: str | None = None

    def failed_nodes(self) -> dict[str, int]:
        """The graph's nodes that did not exit 0 (a traceback, an unhandled signal, killed after the stop)."""
        return {name: code for name, code in self.nodes.items() if code != 0}


class Interrupt:
    """While entered, Ctrl-C and SIGTERM set `event` instead of raising: the work in progress (a search, an
    action, a baseline, a picture) checks it and stops cleanly, and nothing is cut in the middle (a
    KeyboardInterrupt inside PyBullet's client constructor left a traceback from its __del__). `at` is the
    `stage` the first signal came in; `message` is written on stderr then."""

    def __init__(self, message: str = "") -> None:
        self.event, self.message = threading.Event(), message
        self.stage: str | None = None
        self.at: str | None = None

    def __enter__(self) -> "Interrupt":
        self.previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        return self

    def __exit__(self, *exc: Any) -> None:
        for s, handler in self.previous.items():
            signal.signal(s, handler)

    def _on_signal(self, signum: int, frame: object) -> None:
        if not self.event.is_set():
            self.at = self.stage
            if self.message:
                sys.stderr.write(self.message)
        self.event.set()


def run_traverse(args: argparse.Namespace) -> int:
    """`snake traverse`: 0 when the plan is done and every node exited 0; 1 otherwise (interrupted included)."""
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
    _announce(args, settings, out, estimate_s, executing_s)
    start = time.monotonic()
    line = ProgressLine(settings.depth, settings.tier, start, estimate_s)
    outcome = Outcome()
    if args.no_ros:
        _in_process(spec, settings, not args.open_loop, line, outcome)
    else:
        _through_graph(args, settings, out, line, outcome)
    line.close()
    baseline_s = _after_the_plan(args, out, spec, settings, outcome)
    summary = _summary(args, outcome, time.monotonic() - start - baseline_s)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    (out / "plan.json").write_text(json.dumps(outcome.plan, indent=2, allow_nan=False) + "\n")
    if args.json:
        emit_json(summary)
    else:
        print_summary(summary, out)
    return 0 if summary["state"] == "done" and not outcome.interrupted and not outcome.failed_nodes() else 1


def _announce(args: argparse.Namespace, settings: SearchSettings, out: Path, estimate_s: float, executing_s: float) -> None:
    """The two opening lines on stderr: what runs where, and how long it should take."""
    sys.stderr.write(f"snake traverse: {args.terrain} seed {args.seed}, {settings.search} depth {settings.depth} "
                     f"tier {settings.tier} beam {settings.beam} ranker {settings.ranker}"
                     f"{' (open loop)' if args.open_loop else ', receding horizon'}; run folder {out}\n"
                     f"snake traverse: estimated {duration(estimate_s)} in all"
                     + ("" if args.no_ros else f" (graph start-up ~{GRAPH_STARTUP_S:.0f} s, executing "
                                              f"{duration(executing_s)} at real-time factor {args.real_time_factor:g})")
                     + (", including the random-ranker comparison" if args.compare else "")
                     + f"; ROS domain {os.environ.get('ROS_DOMAIN_ID', '0')}\n")


def _after_the_plan(args: argparse.Namespace, out: Path, spec: WorldSpec, settings: SearchSettings,
                    outcome: Outcome) -> float:
    """The baselines, then the pictures, into `outcome`; a Ctrl-C (or SIGTERM) stops them after the step in
    progress and is noted in `outcome.interrupted`. Returns the seconds the baselines took (not part of the
    traversal's wall time)."""
    baseline_start = time.monotonic()
    with Interrupt() as stop:   # (a Ctrl-C that cancelled the plan has been dealt with: this one is new)
        stop.stage = "baselines"
        measure_baselines(spec, settings, outcome.plan, not args.open_loop, args.compare, outcome.baselines,
                          cancel=stop.event)
        baseline_s = time.monotonic() - baseline_start
        if not args.no_render and not stop.event.is_set():
            stop.stage = "rendering"
            outcome.files = _render(out, outcome.bag, outcome.recording, spec, outcome.plan, settings.tier,
                                    outcome.baselines, cancel=stop.event)
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # summary.json and plan.json are written whole
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if stop.at is not None:   # one line; what is done is written
        outcome.interrupted = stop.at
        sys.stderr.write(f"\nsnake traverse: interrupted during the {stop.at}: writing what is done\n")
    return baseline_s


def _summary(args: argparse.Namespace, outcome: Outcome, wall_time_s: float) -> dict[str, Any]:
    """summary.json: the plan's summary, the baselines, the nodes' exit codes and, after a Ctrl-C once the
    plan had ended, where it was interrupted (the reason says so too)."""
    summary = summarize(outcome.plan, args.terrain, args.seed, outcome.start_mean_y, wall_time_s,
                        str(outcome.bag) if outcome.bag else None, outcome.files,
                        "in-process" if args.no_ros else "ros2-graph")
    summary["baselines"] = outcome.baselines
    summary["nodes"] = outcome.nodes
    summary["interrupted"] = outcome.interrupted
    if outcome.interrupted:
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
    if fidelity is not None:
        print(f"predicted vs executed reward {s['predicted_reward']:+.4f} / {s['executed_reward']:+.4f} "
              f"(relative error {100 * fidelity:.1f} %)")
    for b in s.get("baselines", {}).values():
        if "skipped" in b:
            print(f"baseline {b['label']}: skipped ({b['skipped']})")
            continue
        print(f"baseline {b['label']}, same field, {b['sim_time_s']:.1f} s simulated: y_min {b['y_min']:+.3f} m, "
              f"reward {b['reward']:+.4f}{' (' + b['note'] + ')' if b.get('note') else ''}")
    print(f"run folder {out}: " + ", ".join(Path(f).name for f in ["summary.json", *s["files"]] + ([s["bag"]] if s["bag"] else [])))


def _mean_duration(spec: WorldSpec) -> float:
    """The mean duration (s) of the field's atomic actions."""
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
        """A new plan payload (and the planner's state): the line is redrawn when it is due."""
        self.plan, self.state = plan, state or self.state
        self.line.update()

    def text(self) -> str:
        """The line as it reads now."""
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
        """End the live line (what follows on stderr starts on a new line)."""
        self.line.close()


# --- baselines ------------------------------------------------------------------------------------------
GAIT_LABEL = "open-loop sidewinding gait"
RANDOM_LABEL = "beam, random ranker"


def gait_baseline(spec: WorldSpec, actions: int, cancel: threading.Event | None = None) -> dict[str, Any] | None:
    """The open-loop sidewinding gait (search/gait.run_gait, as bench/learning.py's scoreboard runs it) on
    `spec` for the simulated time of `actions` atomic actions, in both directions; the better one (None when
    `cancel` is set before both ran)."""
    gait = SearchSettings.from_config(search="gait", depth=actions, n_actions=len(spec.actions))
    runs = {}
    for direction in (-1, 1):
        if cancel is not None and cancel.is_set():
            return None
        extra = {**gait.extra, "gait_baseline": {**gait.extra["gait_baseline"], "direction": direction}}
        runs[direction] = search_plan(spec, dataclasses.replace(gait, extra=extra))
    best = max(runs, key=lambda d: runs[d].y_min)
    r = runs[best]
    return {"label": GAIT_LABEL, "direction": best, "y_min_by_direction": {str(d): runs[d].y_min for d in runs},
            "y_min": r.y_min, "reward": r.reward, "c_pairwise": r.steps[-1]["c_pairwise"] if r.steps else 0.0,
            "sim_time_s": r.sim_time_s, "step_s": r.sim_time_s / max(len(r.steps), 1),
            "wall_time_s": sum(x.wall_time_s for x in runs.values()), "evaluations": 0, "steps": r.steps}


def random_baseline(spec: WorldSpec, settings: SearchSettings, receding: bool,
                    cancel: threading.Event | None = None) -> dict[str, Any] | None:
    """The same search with the random ranker (settings.ranker_seed), planned and executed in process
    (the clone is exact, so this is what the graph would execute, within millimetres); None when `cancel`
    stopped it."""
    start = time.monotonic()
    random_settings = dataclasses.replace(settings, ranker="random", model=None)
    with Planner.for_settings(random_settings) as planner:
        plan, recording = traverse_in_process(spec, random_settings, planner, receding, cancel=cancel)
    if plan.state == "cancelled":
        return None
    steps = [{"y_min": e.metrics.y_min, "reward": e.metrics.reward, "c_pairwise": e.metrics.c_pairwise}
             for e in plan.executed]
    last = steps[-1] if steps else {"y_min": 0.0, "reward": 0.0, "c_pairwise": 0.0}
    return {"label": RANDOM_LABEL, "ranker_seed": settings.ranker_seed, **last,
            "sim_time_s": float(recording.times[-1] - recording.times[0]),
            "step_s": _mean_duration(spec), "wall_time_s": time.monotonic() - start,
            "evaluations": plan.evaluations, "planning_time_s": plan.search_wall_time_s, "steps": steps}


def measure_baselines(spec: WorldSpec, settings: SearchSettings, plan: dict[str, Any], receding: bool,
                      compare: list[str], into: dict[str, Any] | None = None,
                      cancel: threading.Event | None = None) -> dict[str, Any]:
    """summary.json `baselines` (added to `into` one by one; a set `cancel` stops them, keeping those done):
    the gait for the simulated time the planner executed; with --compare random the random-ranked search
    when the traversal ran to its end (skipped after Ctrl-C, with a note)."""
    executed = len(plan.get("executed", []))
    out: dict[str, Any] = into if into is not None else {}
    stopped = (lambda: cancel.is_set()) if cancel is not None else (lambda: False)
    if executed:
        sys.stderr.write(f"snake traverse: baseline: the {GAIT_LABEL} for {executed} actions' time, both directions\n")
        gait = gait_baseline(spec, executed, cancel)
        if gait is not None:
            out["gait"] = gait
    if "random" in compare and not stopped():
        if plan.get("state") == "done" and executed == settings.depth and settings.ranker != "random":
            sys.stderr.write("snake traverse: baseline: the same search with a random ranker (in process)\n")
            random = random_baseline(spec, settings, receding, cancel)
            if random is not None:
                out["random"] = random
        else:
            why = "the planner already ranks at random" if settings.ranker == "random" else "the traversal did not finish"
            out["random"] = {"label": RANDOM_LABEL, "skipped": why}
    return out


# --- in process -----------------------------------------------------------------------------------------
def _in_process(spec: WorldSpec, settings: SearchSettings, receding: bool, line: ProgressLine,
                outcome: Outcome) -> None:
    """Plan and execute in this process into `outcome`; Ctrl-C (or SIGTERM) cancels the plan (the driver
    ends it `cancelled` within an action or a search's cancel check) and keeps what was executed."""
    with Interrupt("\nsnake traverse: interrupted: cancelling the plan\n") as stop:
        with Planner.for_settings(settings) as planner:
            plan, recording = traverse_in_process(spec, settings, planner, receding, progress=line.update,
                                                  cancel=stop.event, cancel_reason=INTERRUPTED)
    outcome.plan = plan.to_dict()   # the plan's JSON, as the graph publishes it
    outcome.start_mean_y = float(np.mean(recording.positions[0][:, 1]))
    outcome.recording = recording


# --- through the ROS 2 graph ----------------------------------------------------------------------------
def _params_file(args: argparse.Namespace, settings: SearchSettings, out: Path) -> Path:
    """This run's parameter file (kept in the run folder): the package's, with the run's settings."""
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


def _through_graph(args: argparse.Namespace, settings: SearchSettings, out: Path, line: ProgressLine,
                   outcome: Outcome) -> None:
    """Start the graph, run the plan through it, stop it: the plan, the bag and the nodes' exit codes into
    `outcome` (Ctrl-C: a cancelled partial plan; a node that exits mid-run: a failed one)."""
    params = _params_file(args, settings, out)
    outcome.bag = out / "bag"
    launch = argparse.Namespace(params=str(params), ros_args=[], bag=str(outcome.bag), no_record=False,
                                nodes="sim_node,executor_node,planner_node",
                                foxglove=getattr(args, "foxglove", False), foxglove_port=getattr(args, "foxglove_port", 8765))
    procs: list[tuple[str, subprocess.Popen]] = []
    logs = []
    outcome.plan = {"state": "failed", "reason": "the graph did not start", "executed": [], "actions": []}
    shutdown.install()   # Ctrl-C / SIGTERM: the stop flag, seen between two steps; a clean stop and a partial summary
    try:
        for name, argv in launch_commands(launch):
            shutdown.check()
            log = open(out / f"{name}.log", "w")
            logs.append(log)
            procs.append((name, subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, **child_options())))
            if name == "foxglove_node":
                sys.stderr.write(f"snake traverse: live view on ws://127.0.0.1:{launch.foxglove_port} "
                                 "(Foxglove: Open connection > Foxglove WebSocket; layout docs/foxglove_layout.json)\n")
        _drive(procs, args.timeout, line, outcome)
    except shutdown.Interrupted:
        sys.stderr.write("\nsnake traverse: interrupted while the graph started: stopping it\n")
        outcome.plan = {"state": "cancelled", "reason": f"{INTERRUPTED} before the plan started", "executed": [],
                        "actions": []}
    finally:
        outcome.nodes = stop_processes(procs, 15.0, who="snake traverse")
        for log in logs:
            log.close()
    line.close()   # the live line ends before anything else is written on stderr
    sys.stderr.write("snake traverse: graph stopped (" + ", ".join(f"{n} {c}" for n, c in outcome.nodes.items()) + ")\n")
    _ensure_readable(outcome.bag)


def _ensure_readable(bag: Path) -> None:
    """A recorder that did not close its bag (killed) leaves it to `snake bag recover`: do that here."""
    try:
        with BagReader(bag):
            return
    except BagError:
        recover(bag)


def _drive(procs: list[tuple[str, subprocess.Popen]], timeout: float, line: ProgressLine, outcome: Outcome) -> None:
    """Run the plan through the graph with the traversal client into `outcome`; Ctrl-C cancels it (a partial
    plan); a node that exits, a service that does not answer or a refusal fails it with the reason."""
    try:
        with TraverseClient(procs, line.update) as client:
            try:
                outcome.plan, outcome.start_mean_y = client.run(timeout)
            except shutdown.Interrupted:   # Ctrl-C or SIGTERM, seen by the client between two waits
                sys.stderr.write("\nsnake traverse: interrupted: cancelling the plan and stopping the graph\n")
                outcome.plan, outcome.start_mean_y = client.cancel(), client.start_mean_y
            except TraverseError as exc:
                sys.stderr.write(f"snake traverse: error: {exc}\n")
                outcome.plan, outcome.start_mean_y = client.ended("failed", str(exc)), client.start_mean_y
    except TraverseError as exc:   # the client could not start
        sys.stderr.write(f"snake traverse: error: {exc}\n")
        outcome.plan = {"state": "failed", "reason": str(exc), "executed": [], "actions": []}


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
