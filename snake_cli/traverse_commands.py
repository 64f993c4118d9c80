"""`snake traverse`: the main job. A rubble field crossed by the SVM-guided beam search in receding-horizon
mode, through the real ROS 2 graph (sim, executor, planner, recorder as processes) or in process
(`--no-ros`), leaving a run folder: the bag, run.gif, the Fig.-2-style strip, the plots and summary.json.
Beside the planner's result it measures its baselines on the same field for the same simulated time: the
open-loop sidewinding gait (always; best of its two directions) and, with `--compare random`, the same
search with a random ranker. Ctrl-C (or SIGTERM) at any point writes what is done so far (summary.json with
where it was interrupted, plan.json) and exits 1."""
from __future__ import annotations

import argparse
from typing import Any

from snake_planner_node.core.names import RANKER_NAMES, REMOTE_BACKENDS, TREE_SEARCHES
from snake_config.node_params import node_parameters

from .common import non_negative_float, non_negative_int, positive_float, positive_int
from .node_commands import add_domain_option, add_foxglove_options
from .traverse_run import run_traverse
from .search_options import add_beam_options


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


def register(sub: argparse._SubParsersAction) -> None:
    """Add the `traverse` command to the `snake` parser."""
    p = sub.add_parser("traverse", help="the main job: cross a rubble field with the SVM-guided planner, through the ROS 2 graph",
                       description=__doc__)
    p.add_argument("--terrain", default="rubble", help="terrain of config/terrains.yaml (default: rubble)")
    p.add_argument("--seed", type=non_negative_int, default=None, help="terrain seed (default: a new one, printed)")
    node = planner_defaults()   # the graph's planner: its parameter defaults are this command's
    p.add_argument("--search", default=node["search"], choices=TREE_SEARCHES,
                   help=f"search (default: {node['search']}, planner_node's)")
    p.add_argument("--depth", type=positive_int, default=TRAVERSE_DEPTH, help=f"actions in all (default: {TRAVERSE_DEPTH}, the paper's)")
    p.add_argument("--tier", type=positive_int, default=node["tier"], help=f"tier depth: replanning period (default: {node['tier']})")
    p.add_argument("--beam", type=positive_int, default=node["beam"], help=f"K: actions kept per node (default: {node['beam']})")
    p.add_argument("--ranker", default=node["ranker"], choices=RANKER_NAMES, help=f"ranker (default: {node['ranker']})")
    p.add_argument("--explore", type=non_negative_int, default=node["explore"],
                   help=f"beam slots per node given to seeded random picks (default: {node['explore']})")
    add_beam_options(p, node)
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
    robot = p.add_argument_group("a robot that is not the model (the planner and the twin keep the package's model)")
    robot.add_argument("--gap", default=None, metavar="NAME",
                       help="run the robot with a reality gap of config/reality_gaps.yaml (friction_low, friction_high, "
                            "mass_heavy, motors_weak, latency, noise, terrain_unknown, combined); latency and noise: "
                            "--no-ros only")
    robot.add_argument("--robot-config-dir", default=None, metavar="DIR",
                       help="run the robot (sim_node) with DIR's robot/terrains/atomic_actions/physics/reward YAML")
    robot.add_argument("--twin", action="store_true",
                       help="plan from a twin of the robot's measured state (twin_node) instead of the robot's own "
                            "simulator state (sim/snapshot)")
    robot.add_argument("--plan-while-moving", type=positive_float, default=None, metavar="M",
                       help="search round k+1 from round k's predicted end while round k runs; run it when the "
                            "measured bodies end within M metres of the prediction, else search again")
    robot.add_argument("--commit-actions", type=positive_int, default=None, metavar="K",
                       help="receding horizon: run only the first K actions of each round's search, then search "
                            "again from the measurement (shorter rounds for a robot the model mispredicts)")
    add_domain_option(p)
    add_foxglove_options(p)
    p.set_defaults(run=run_traverse)
