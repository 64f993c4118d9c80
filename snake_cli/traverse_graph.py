"""The traversal of `snake traverse` through the real ROS 2 graph: the run's parameter file, the node
processes (sim, executor, planner, recorder, optionally twin and foxglove) started and stopped, the plan
driven through the traversal client, and the bag made readable."""
from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import yaml

from snake_bag import BagError
from snake_bag.core.reader import BagReader
from snake_bag.core.recover import recover
from snake_config.node_params import params_file
from snake_planner_node.core.search import SearchSettings
from snake_planner_node.core.traverse import RobotSetup
from snake_planner_node.ros.traverse_client import TraverseClient, TraverseError
from snake_sim_node.core.gaps import write_robot_config
from snake_ros import graph_names, shutdown

from .graph_processes import GraphProcesses
from .node_commands import launch_commands
from .traverse_progress import INTERRUPTED, Outcome, ProgressLine


DIAGNOSTICS = "/diagnostics"
GRAPH_STARTUP_S = 30.0   # starting the four node processes and their discovery (loaded 2-core machine)


# --- through the ROS 2 graph ----------------------------------------------------------------------------
def _params_file(args: argparse.Namespace, settings: SearchSettings, out: Path, setup: RobotSetup | None = None) -> Path:
    """This run's parameter file (kept in the run folder): the package's, with the run's settings; a robot
    that is not the model gets its own config folder (sim_node's config_dir) and, with --twin, the planner
    plans from twin_node's snapshot (which keeps the package's model)."""
    setup = setup or RobotSetup()
    params = yaml.safe_load(params_file().read_text())
    sim = params["/snake/sim_node"]["ros__parameters"]
    sim.update(terrain=args.terrain, seed=args.seed, real_time_factor=float(args.real_time_factor))
    if setup.gap.changes_spec:
        sim["config_dir"] = str(write_robot_config(setup.gap, out / "robot_config", setup.config_dir).resolve())
    elif setup.config_dir:
        sim["config_dir"] = str(Path(setup.config_dir).resolve())
    if setup.gap.has_latency or setup.gap.has_noise:   # what the robot's commands and measurements go through
        sim.update(command_latency_ticks=list(setup.gap.latency_ticks), joint_state_noise=float(setup.gap.joint_noise),
                   body_pose_noise=float(setup.gap.pose_noise), gap_seed=int(setup.gap.seed))
    params["/snake/twin_node"]["ros__parameters"].update(terrain=args.terrain, seed=args.seed)
    if setup.twin is not None:
        params["/snake/planner_node"]["ros__parameters"]["snapshot_service"] = "twin/snapshot"
    if getattr(args, "plan_while_moving", None):
        params["/snake/planner_node"]["ros__parameters"]["plan_while_moving"] = float(args.plan_while_moving)
    if getattr(args, "commit_actions", None):
        params["/snake/planner_node"]["ros__parameters"]["commit_actions"] = int(args.commit_actions)
    planner = params["/snake/planner_node"]["ros__parameters"]
    # The node's parameters are options (the node resolves them itself): the tier and beam asked for, not the
    # resolved ones (an exhaustive search's tier is its depth, out of the tier parameter's range).
    planner.update(search=settings.search, depth=settings.depth, tier=args.tier, beam=args.beam,
                   ranker=settings.ranker, model=settings.model or "", explore=settings.explore,
                   explore_pool=settings.explore_pool, root_beam=settings.root_beam or 0,
                   leaf_beam=settings.leaf_beam or 0,
                   stall_root_beam=settings.stall_root_beam or 0, stall_gain=settings.stall_gain,
                   backtrack_fallback=settings.backtrack_fallback,
                   by_category=settings.by_category, ranker_seed=settings.ranker_seed,
                   oracle_lookahead=settings.oracle_lookahead, workers=settings.workers,
                   backend=settings.backend, receding_horizon=not args.open_loop)
    path = out / "params.yaml"
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    return path


def _through_graph(args: argparse.Namespace, settings: SearchSettings, out: Path, line: ProgressLine,
                   outcome: Outcome, setup: RobotSetup | None = None) -> None:
    """Start the graph, run the plan through it, stop it: the plan, the bag and the nodes' exit codes into
    `outcome` (Ctrl-C: a cancelled partial plan; a node that exits mid-run: a failed one)."""
    params = _params_file(args, settings, out, setup)
    outcome.bag = out / "bag"
    twin = ",twin_node" if setup is not None and setup.twin is not None else ""
    launch = argparse.Namespace(params=str(params), ros_args=[], bag=str(outcome.bag), no_record=False,
                                nodes="sim_node,executor_node,planner_node" + twin,
                                foxglove=getattr(args, "foxglove", False), foxglove_port=getattr(args, "foxglove_port", 8765))
    graph = GraphProcesses(who="snake traverse")
    logs = []
    outcome.plan = {"state": "failed", "reason": "the graph did not start", "executed": [], "actions": []}
    shutdown.install()   # Ctrl-C / SIGTERM: the stop flag, seen between two steps; a clean stop and a partial summary
    try:
        for name, argv in launch_commands(launch):
            shutdown.check()
            log = open(out / f"{name}.log", "w")
            logs.append(log)
            graph.start(name, argv, stdout=log, stderr=subprocess.STDOUT)
            if name == "foxglove_node":
                sys.stderr.write(f"snake traverse: live view on ws://127.0.0.1:{launch.foxglove_port} "
                                 "(Foxglove: Open connection > Foxglove WebSocket; layout docs/foxglove_layout.json)\n")
        _drive(graph.procs, args.timeout, line, outcome)
    except shutdown.Interrupted:
        sys.stderr.write("\nsnake traverse: interrupted while the graph started: stopping it\n")
        outcome.plan = {"state": "cancelled", "reason": f"{INTERRUPTED} before the plan started", "executed": [],
                        "actions": []}
        outcome.interrupted = "start-up"
    finally:
        outcome.nodes = graph.stop_all(15.0)
        for log in logs:
            log.close()
    line.close()   # the live line ends before anything else is written on stderr
    sys.stderr.write("snake traverse: graph stopped (" + ", ".join(f"{n} {c}" for n, c in outcome.nodes.items()) + ")\n")
    _ensure_readable(outcome.bag)
    outcome.late_commands = late_commands(outcome.bag)


def late_commands(bag: Path) -> int | None:
    """How many commands reached the robot late: the last count sim_node reported on /diagnostics, read from
    the run's bag (0 when it reported none; None when the bag cannot say)."""
    count = 0
    try:
        with BagReader(bag) as reader:
            if DIAGNOSTICS not in reader.topics:
                return 0
            for _, array in reader.decoded([DIAGNOSTICS]):
                for status in array.status:
                    values = {kv.key: kv.value for kv in status.values}
                    if status.name == graph_names.SIM_DIAGNOSTIC_NAME and values.get("event") == graph_names.SIM_LATE_EVENT:
                        count = max(count, int(values.get("late_commands", 0)))
    except (BagError, ValueError):
        return None
    return count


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
                outcome.interrupted = "plan"
            except TraverseError as exc:
                sys.stderr.write(f"snake traverse: error: {exc}\n")
                outcome.plan, outcome.start_mean_y = client.ended("failed", str(exc)), client.start_mean_y
    except TraverseError as exc:   # the client could not start
        sys.stderr.write(f"snake traverse: error: {exc}\n")
        outcome.plan = {"state": "failed", "reason": str(exc), "executed": [], "actions": []}
