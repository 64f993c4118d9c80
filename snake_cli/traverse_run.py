"""The `snake traverse` run: the search settings and robot of its arguments, the run folder, the plan (in
process or through the graph), then the baselines, the pictures and the summary; Ctrl-C (or SIGTERM) at any
point writes what is done so far (summary.json with where it was interrupted, plan.json) and exits 1."""
from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from snake_planner_node.core.search import SearchError, SearchSettings
from snake_planner_node.core.traverse import RobotSetup
from snake_config.loader import ConfigError
from snake_sim_node.core.gaps import NO_GAP, RealityGap, gap_named
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.twin import TwinSettings

from .common import CommandError, RunFolder, default_model, duration, emit_json
from .search_commands import check_cost, check_ranker
from .traverse_baselines import measure_baselines
from .traverse_graph import GRAPH_STARTUP_S, _through_graph
from .traverse_local import _in_process
from .traverse_pictures import _render
from .traverse_progress import Interrupt, Outcome, ProgressLine, _mean_duration
from .traverse_summary import _summary, print_summary
from .search_options import beam_settings


def _settings(args: argparse.Namespace, n_actions: int) -> SearchSettings:
    """The traversal's search settings, resolved once against the field's action set (CommandError if bad)."""
    model = default_model(args.model, args.ranker)
    if model is not None and not Path(model).is_file():
        raise CommandError(f"no such model file: {model}")
    try:
        return SearchSettings.from_config(n_actions=n_actions, search=args.search, depth=args.depth, tier=args.tier,
                                          beam=args.beam, ranker=args.ranker, model=model, explore=args.explore,
                                          **beam_settings(args), workers=args.workers, backend=args.backend,
                                          ray_address=args.ray_address)
    except SearchError as exc:
        raise CommandError(str(exc)) from None


def robot_setup(args: argparse.Namespace, spec: WorldSpec) -> RobotSetup:
    """The robot of --gap / --robot-config-dir / --twin (CommandError, one line, when they cannot run)."""
    try:
        gap = gap_named(args.gap) if args.gap else RealityGap(NO_GAP)
        if args.robot_config_dir is not None:
            if not Path(args.robot_config_dir).is_dir():
                raise CommandError(f"--robot-config-dir {args.robot_config_dir}: no such folder")
            WorldSpec.load(spec.terrain.name, spec.terrain.seed, args.robot_config_dir)   # its files are checked now
    except ConfigError as exc:
        raise CommandError(str(exc)) from None
    return RobotSetup(gap=gap, config_dir=args.robot_config_dir, twin=TwinSettings() if args.twin else None)


def run_traverse(args: argparse.Namespace) -> int:
    """`snake traverse`: 0 when the plan is done and every node exited 0; 1 otherwise (interrupted included)."""
    if args.seed is None:
        args.seed = int.from_bytes(os.urandom(3), "big")
    try:
        spec = WorldSpec.load(args.terrain, args.seed)
    except ConfigError as exc:
        raise CommandError(str(exc)) from None
    setup = robot_setup(args, spec)
    settings = _settings(args, len(spec.actions))
    check_ranker(settings)   # e.g. a model for another action set: refused before the run folder is made
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d_%H%M%S")
    out = Path(args.out or Path("runs") / f"traverse_{args.terrain}_{args.seed}_{stamp}")
    if out.exists() and any(out.iterdir()):
        raise CommandError(f"run folder {out} exists and is not empty")
    pipelined = bool(args.plan_while_moving) and not args.open_loop
    _, planning_s = check_cost("traverse", settings, args.force, searches=1 + len(set(args.compare)),
                               pipelined=pipelined, commit_actions=None if args.open_loop else args.commit_actions)
    executing_s = settings.depth * _mean_duration(spec) / args.real_time_factor if args.real_time_factor else 0.0
    estimate_s = planning_s + (executing_s if not args.no_ros else 0.0) + (0.0 if args.no_ros else GRAPH_STARTUP_S)
    if args.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)   # this process's DDS participant and every node's
    folder = RunFolder(out)   # this run's until it ends: a second run into the same --out is refused
    try:
        return _run(args, spec, setup, settings, out, estimate_s, executing_s)
    finally:
        folder.close()


def _run(args: argparse.Namespace, spec: WorldSpec, setup: RobotSetup, settings: SearchSettings, out: Path,
         estimate_s: float, executing_s: float) -> int:
    """The traversal into the claimed run folder `out`: plan, baselines, pictures, summary; the exit code."""
    _announce(args, settings, out, estimate_s, executing_s)
    start = time.monotonic()
    line = ProgressLine(settings.depth, settings.tier, start, estimate_s)
    outcome = Outcome()
    if args.no_ros:
        _in_process(spec, settings, not args.open_loop, line, outcome, setup, args.plan_while_moving, args.commit_actions)
    else:
        _through_graph(args, settings, out, line, outcome, setup)
    line.close()
    baseline_s = _after_the_plan(args, out, spec, settings, outcome)
    summary = _summary(args, outcome, time.monotonic() - start - baseline_s, setup)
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
                     + ("" if args.no_ros else f"; ROS domain {os.environ.get('ROS_DOMAIN_ID', '0')}") + "\n")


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
        # (a graph run that executed nothing has nothing of its own to draw: its bag may hold another graph's)
        executed = bool(outcome.plan.get("executed")) or args.no_ros
        if not args.no_render and not stop.event.is_set() and executed:
            stop.stage = "rendering"
            outcome.files = _render(out, outcome.bag, outcome.recording, spec, outcome.plan, settings.tier,
                                    outcome.baselines, cancel=stop.event)
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # summary.json and plan.json are written whole
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if stop.at is not None:   # one line; what is done is written
        outcome.interrupted = stop.at
        sys.stderr.write(f"\nsnake traverse: interrupted during the {stop.at}: writing what is done\n")
    return baseline_s
