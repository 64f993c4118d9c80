"""How every node of snake_atomic starts, spins and stops: one place.

rclpy's own signal handler shuts the context down from its signal thread, at any moment: a timer, a
background thread or the sim's run loop then publishes on an invalid context (RCLError tracebacks, exit 1,
"Failed to publish log message to rosout"). Our nodes instead start rclpy without its handlers and let
SIGINT and SIGTERM set a flag (snake_ros.shutdown: nothing is ever raised asynchronously); spin()
and the run loops look at it between two short waits, and run_node() winds the node down, destroys it
(which stops its threads first) and calls rclpy.try_shutdown(): a deterministic order, the context valid
until the end. A node that its stop bound forces out exits non-zero (shutdown.FORCED_EXIT_CODE)."""
from __future__ import annotations

import argparse
import faulthandler
import sys
from pathlib import Path
from typing import Any, Callable

import rclpy
import yaml
from rclpy.exceptions import ParameterException
from rclpy.signals import SignalHandlerOptions

from snake_config.loader import ConfigError
from snake_config.node_params import params_file
from snake_msgs_json import PayloadError, read_yaml_file
from snake_ros import shutdown


def init(args: list[str] | None = None) -> None:
    """rclpy.init without rclpy's signal handlers; SIGINT and SIGTERM set shutdown.requested() (a signal
    received before, during the imports, stays recorded). Raises StartupError (one line) when rclpy refuses
    its arguments (e.g. a --params-file that is not valid YAML)."""
    shutdown.install()
    check_params_files(args)   # before rcl, which logs its own multi-line parse error first
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:   # _rclpy.RCLError (private type): a bad argument or parameter file
        if type(exc).__name__ != "RCLError":
            raise
        first = next((line.strip() for line in str(exc).splitlines() if line.strip()), type(exc).__name__)
        raise StartupError(f"bad ROS arguments: {first.split(', at ')[0]}") from None



def check_params_files(args: list[str] | None) -> None:
    """StartupError (one line) when a `--params-file FILE` of `args` is missing or not a YAML mapping."""
    args = list(args or [])
    for i, arg in enumerate(args[:-1]):
        if arg != "--params-file":
            continue
        path = args[i + 1]
        try:
            data = read_yaml_file(path, f"parameter file {path}")     # size and nesting bounded
        except PayloadError as exc:
            raise StartupError(str(exc)) from None
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
            problem = getattr(exc, "problem", None) or type(exc).__name__
            raise StartupError(f"parameter file {path} is not valid YAML{where}: {problem}") from None
        if not isinstance(data, dict):
            raise StartupError(f"parameter file {path} must be a YAML mapping of node names to ros__parameters")



def add_node_options(parser: argparse.ArgumentParser, params: bool = True) -> None:
    """A node's own options: --params FILE (when the node starts from the package's parameter file) and
    --ros-args (everything after it goes to rclpy)."""
    if params:
        parser.add_argument("--params", metavar="FILE", default=None,
                            help="ROS 2 parameter file (ros__parameters format; default: the package's config/snake_params.yaml)")
    parser.add_argument("--ros-args", dest="ros_args", nargs=argparse.REMAINDER, default=[],
                        help="everything after it goes to ROS (e.g. --ros-args -p real_time_factor:=0.0 -r __ns:=/snake2)")


def command_line(name: str, args: list[str] | None, params: bool = True,
                 parser: argparse.ArgumentParser | None = None) -> list[str]:
    """rclpy's argv from node `name`'s command line `[program] [--params FILE] [--ros-args ...]` (None:
    sys.argv; `parser`: one with more options, made with add_node_options). With `params`, the parameter file
    comes first (default: the package's config/snake_params.yaml), so that the user's --ros-args override it.
    A usage error exits 2 (argparse); a missing parameter file is a StartupError."""
    if parser is None:
        parser = argparse.ArgumentParser(prog=name, description=f"{name} of snake_atomic (a ROS 2 node)")
        add_node_options(parser, params)
    argv = sys.argv if args is None else list(args)
    options = parser.parse_args(argv[1:])
    rest = [a for a in options.ros_args if a != "--ros-args"]
    if not params:
        return [name, "--ros-args", *rest] if rest else [name]
    path = options.params or str(params_file())
    if not Path(path).is_file():
        raise StartupError(f"no such parameter file: {path}")
    return [name, "--ros-args", "--params-file", path, *rest]


def spin(node, executor=None, until=None, stoppable: bool = True) -> None:
    """Spin in short waits until the context shuts down, until() is true or (when `stoppable`) SIGINT /
    SIGTERM asked to stop (shutdown.requested(): at most 0.1 s later). `stoppable` False serves the
    callbacks a wind-down still needs (a resume call, a cancel) after the signal."""
    if executor is None:
        executor = rclpy.get_global_executor()
        executor.add_node(node)
    while node.context.ok() and not (stoppable and shutdown.requested()) and not (until is not None and until()):
        executor.spin_once(timeout_sec=0.1)



class StartupError(Exception):
    """A node cannot start: one line for the user."""



# A node that cannot start (bad parameter type or value, bad config) says why in one line and exits 2.
STARTUP_ERRORS = (ConfigError, ParameterException, ValueError, StartupError)



def startup_error(name: str, exc: Exception) -> int:
    """Write `<node>: error: <exc>` to stderr; the exit code 2."""
    sys.stderr.write(f"{name}: error: {exc}\n")
    return 2



def start_node(make_node: Callable[[], Any], name: str, args: list[str] | None,
               stop_bound: float = shutdown.STOP_BOUND_S, reraise: tuple[type[Exception], ...] = (),
               params: bool = True) -> Any:
    """The first half of a node's main(): its command line `args` read (`command_line`, with `params`), rclpy
    started (`init`) and the node made. When it cannot start,
    rclpy is shut down and the exit code comes back instead of a node: 2 with one line on stderr for a bad
    parameter or config, 0 for a Ctrl-C / SIGTERM before the node was to be made; an error of `reraise` (one
    the caller reports itself) is raised. From a signal on, the process has `stop_bound` s to stop
    (shutdown.exit_within): a stuck DDS call never keeps a node alive."""
    shutdown.exit_within(stop_bound, name)
    faulthandler.enable(all_threads=True)   # a crash inside a C library (SIGSEGV) leaves every thread's stack in the log
    try:
        init(command_line(name, args, params))   # SIGINT / SIGTERM from here (or since the module's top): the stop flag
        if shutdown.requested():   # during the imports or rclpy's start: the node is not made
            rclpy.try_shutdown()
            return 0
        return make_node()   # (a signal while it is made: main()'s spin returns at once, the node is destroyed)
    except BaseException as exc:
        rclpy.try_shutdown()
        if isinstance(exc, STARTUP_ERRORS) and not isinstance(exc, reraise):
            return startup_error(name, exc)
        raise


def run_node(make_node: Callable[[], Any], name: str, args: list[str] | None, *,
             stop_bound: float = shutdown.STOP_BOUND_S, run: Callable[[Any], None] = spin,
             wind_down: Callable[[Any], None] | None = None, reraise: tuple[type[Exception], ...] = (),
             params: bool = True) -> int:
    """A node's whole main(): started (start_node), run until Ctrl-C / SIGTERM (`run`, by default spin),
    wound down while rclpy still runs (`wind_down`: a bag finished, a plan cancelled, a closing line),
    destroyed, and rclpy shut down - in this order, however `run` ends. The exit code: 0, or start_node's."""
    node = start_node(make_node, name, args, stop_bound, reraise, params)
    if isinstance(node, int):   # it could not start
        return node
    try:
        run(node)
    finally:
        try:
            if wind_down is not None:
                wind_down(node)
        finally:
            try:
                node.destroy_node()
            finally:
                rclpy.try_shutdown()
    return 0
