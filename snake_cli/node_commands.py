"""`snake launch` (the whole graph as separate processes with one parameter file), and the entries of
`snake sim_node | executor_node | planner_node | twin_node` in `snake --help` (snake_cli.main runs a node's own
main, the same as its console script and `ros2 run snake_atomic <node>`)."""
from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import yaml

import snake_msgs_json
from snake_bag.ros.foxglove_clients import FoxgloveError, import_foxglove
from snake_bag.ros.recorder_node import IO_NODE
from snake_config.node_params import params_file
from snake_ros import node_runner, shutdown

from .common import CommandError
from .graph_processes import GraphProcesses
from .main import NODES as NODE_MODULES

NODES = {
    "sim_node": "the simulator: physics, /clock, joint states, body poses, markers, sim/snapshot",
    "executor_node": "the action executor: atomic_action ids -> joint_commands, action_status",
    "planner_node": "the planner: snapshot, search, plan, execute (planner/plan, planner/cancel)",
    "twin_node": "the twin: the planner's model at the robot's measured state (joint_states, body_poses -> twin/snapshot)",
}
# `snake launch` stops the graph in this order (the recorder last, so it records the end).
LAUNCH_ORDER = ["sim_node", "executor_node", "planner_node"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add `snake sim_node|executor_node|planner_node|twin_node` (their entries in `snake --help`: the node's
    own main reads its arguments) and `snake launch` to the `snake` subcommands."""
    for name, help_text in NODES.items():
        sub.add_parser(name, help=help_text + f" (`{name} --help`)", add_help=False)

    p = sub.add_parser("launch", help="start the whole graph (sim, executor, planner, recorder) as processes; Ctrl-C stops all",
                       description="Start sim_node, executor_node, planner_node (and recorder_node unless --no-record) as "
                                   "separate processes with one parameter file; Ctrl-C stops them all cleanly.")
    node_runner.add_node_options(p)
    p.add_argument("--bag", metavar="DIR", default=None, help="bag folder of the recorder (default: a new folder under runs/)")
    p.add_argument("--no-record", action="store_true", help="do not start the recorder")
    p.add_argument("--nodes", default=",".join(LAUNCH_ORDER),
                   help=f"comma-separated nodes to start (default: {','.join(LAUNCH_ORDER)})")
    p.add_argument("--stop-timeout", type=float, default=10.0, help="seconds to wait after Ctrl-C before killing (default 10)")
    add_domain_option(p)
    add_foxglove_options(p)
    p.set_defaults(run=run_launch)


MAX_DOMAIN_ID = 101   # the largest ROS_DOMAIN_ID whose DDS ports stay below the Linux ephemeral range


def domain_id(text: str) -> int:
    """A ROS_DOMAIN_ID, 0..101 (argparse type)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer 0..{MAX_DOMAIN_ID}, got {text!r}") from None
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise argparse.ArgumentTypeError(f"expected an integer 0..{MAX_DOMAIN_ID}, got {value}")
    return value


def add_domain_option(p: argparse.ArgumentParser) -> None:
    """--domain-id of `snake launch` and `snake traverse`: the graph's DDS domain (ROS_DOMAIN_ID)."""
    p.add_argument("--domain-id", type=domain_id, default=None, metavar="N",
                   help="ROS_DOMAIN_ID of every node (0..101; default: the environment's, else 0). Two graphs on "
                        "one network see each other unless their domains differ")


def add_foxglove_options(p: argparse.ArgumentParser) -> None:
    """--foxglove / --foxglove-port of `snake launch` and `snake traverse` (the live view; the foxglove extra)."""
    p.add_argument("--foxglove", action="store_true",
                   help="also start foxglove_node: watch live in Foxglove on ws://127.0.0.1:PORT (through the graph; the foxglove extra)")
    p.add_argument("--foxglove-port", type=int, default=8765, metavar="PORT", help="port of foxglove_node (default 8765)")


def check_param_files(argv: list[str]) -> None:
    """CommandError (one line) for a --params-file that is too large or nested too deep for the parsers."""
    try:
        snake_msgs_json.check_param_files(argv)
    except snake_msgs_json.PayloadError as exc:
        raise CommandError(str(exc)) from None


# --- snake launch ---------------------------------------------------------------------------------------
def shared_parameters(ros_args: list[str], folder: Path) -> list[str]:
    """The launcher's --ros-args for every node, its `-p NAME:=VALUE` moved into a `/**` section of a parameter
    file (written once, in `folder`, which the launcher removes when the graph has stopped): a parameter for
    every node, which a node that does not have it ignores, where a -p to one node is checked (an unknown one
    stops the node)."""
    shared, rest, i = {}, [], 0
    while i < len(ros_args):
        if ros_args[i] in ("-p", "--param") and i + 1 < len(ros_args) and ":=" in ros_args[i + 1]:
            name, value = ros_args[i + 1].split(":=", 1)
            shared[name] = yaml.safe_load(value) if value.strip() else ""
            i += 2
            continue
        rest.append(ros_args[i])
        i += 1
    if not shared:
        return rest
    path = Path(folder) / "launch_parameters.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": shared}}))
    return ["--params-file", str(path), *rest]


def launch_commands(args: argparse.Namespace, scratch: Path | None = None) -> list[tuple[str, list[str]]]:
    """(name, argv) of every process `snake launch` starts, in start order; `scratch`: the folder of the
    shared parameter file when --ros-args has a -p (required then)."""
    params = args.params or str(params_file())
    if not Path(params).is_file():
        raise CommandError(f"no such parameter file: {params}")
    check_param_files(["--params-file", params])   # one line now, not every node failing after the start
    wanted = [n.strip() for n in args.nodes.split(",") if n.strip()]
    unknown = [n for n in wanted if n not in NODES]
    if unknown:
        raise CommandError(f"unknown node(s) {unknown}: choose from {', '.join(NODES)}")
    def node(name: str) -> list[str]:   # as `ros2 run snake_atomic NAME` starts it: the node module's main
        return [sys.executable, "-m", NODE_MODULES[name]]
    ros_args = list(args.ros_args or [])
    if any(a in ("-p", "--param") for a in ros_args):
        if scratch is None:
            raise ValueError("launch_commands: a -p for every node needs a scratch folder")
        ros_args = shared_parameters(ros_args, scratch)
    extra = ["--ros-args", *ros_args] if ros_args else []
    commands = []
    if not args.no_record:
        bag = args.bag or str(Path("runs") / datetime.now(timezone.utc).strftime("launch_%Y%m%d_%H%M%S"))
        # The recorder takes ROS arguments only; its own section may be added to the same parameter file.
        commands.append(("recorder_node", node("recorder_node") + ["--ros-args", "--params-file", params, "-p", f"bag:={bag}"]))
    if getattr(args, "foxglove", False):
        try:
            import_foxglove()   # a missing extra is one line now, not a node that dies after the graph started
        except FoxgloveError as exc:
            raise CommandError(str(exc)) from None
        # Started after the recorder and stopped just before it; a foxglove_node section of the file applies.
        commands.append(("foxglove_node", node("foxglove_node") + ["--ros-args", "--params-file", params,
                                                  "-p", f"port:={int(getattr(args, 'foxglove_port', 8765))}"]))
    for n in wanted:
        node_extra = extra
        if n == "planner_node" and not args.no_record:
            # "Everything is logged": a plan waits until the recorder subscribes to the planner's topics (the
            # user's --ros-args come after, so -p wait_for_node:='' turns it off).
            node_extra = ["--ros-args", "-p", f"wait_for_node:={IO_NODE}", *ros_args]
        commands.append((n, node(n) + ["--params", params, *node_extra]))
    return commands


def run_launch(args: argparse.Namespace) -> int:
    """`snake launch`: start the graph's processes, wait for Ctrl-C or a node's exit, stop them all in order."""
    with tempfile.TemporaryDirectory(prefix="snake_launch_") as scratch:   # removed once the graph has stopped
        return _launch(launch_commands(args, Path(scratch)), args)


def _launch(commands: list[tuple[str, list[str]]], args: argparse.Namespace) -> int:
    """Run `commands` as the graph until Ctrl-C or a node's exit, then stop them all in order."""
    if args.domain_id is not None:
        os.environ["ROS_DOMAIN_ID"] = str(args.domain_id)   # inherited by every node started below
    sys.stderr.write(f"snake launch: ROS domain {os.environ.get('ROS_DOMAIN_ID', '0')}, discovery "
                     f"{os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET (the default)')}\n")
    graph = GraphProcesses()
    interrupted = False

    def on_signal(signum: int, frame: object) -> None:
        nonlocal interrupted
        interrupted = True

    previous = {s: signal.signal(s, on_signal) for s in shutdown.SIGNALS}   # SIGHUP too: a closed terminal
    try:
        for name, argv in commands:
            # Own session: a terminal's Ctrl-C reaches only us, and we stop the nodes in order; they get
            # SIGTERM if we die without stopping them (graph_processes.child_options).
            proc = graph.start(name, argv)
            sys.stderr.write(f"snake launch: started {name} (pid {proc.pid})\n")
        failed = None
        while not interrupted and failed is None:
            time.sleep(0.1)
            failed = graph.exited()
        if failed:
            code = dict(graph.procs)[failed].returncode
            sys.stderr.write(f"snake launch: {failed} exited with code {code}: stopping the graph\n")
    finally:
        codes = graph.stop_all(args.stop_timeout)
        for s, handler in previous.items():
            signal.signal(s, handler)
    # Every node handles SIGINT and exits 0: one that died of it (-2) printed a KeyboardInterrupt traceback.
    bad = {n: c for n, c in codes.items() if c != 0}
    sys.stderr.write("snake launch: stopped " + ", ".join(f"{n} ({c})" for n, c in codes.items()) + "\n")
    if bad:
        sys.stderr.write("snake launch: error: node(s) did not exit 0: "
                         + ", ".join(f"{n} ({c})" for n, c in bad.items()) + " (see their output above)\n")
    return 0 if interrupted and not bad else 1
