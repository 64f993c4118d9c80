"""What the nodes share about ROS: topic names, the QoS of every topic (chosen on purpose, one place), and
message <-> numpy conversions. Imported by nodes only; the core never imports rclpy.

| topic | type | QoS | why |
|---|---|---|---|
| `/clock` | rosgraph_msgs/Clock | best effort, keep last 1 | what rclpy's time source subscribes with; only the newest time matters |
| `joint_states` | sensor_msgs/JointState | reliable, keep last 10, volatile | the ROS convention; the executor expands from them |
| `body_poses` | geometry_msgs/PoseArray | reliable, keep last 10 | same stream as joint states, recorded |
| `markers` | visualization_msgs/MarkerArray | reliable, keep last 1, transient local | the snake bodies; a late viewer sees the snake at once |
| `terrain_markers` | visualization_msgs/MarkerArray | reliable, keep last 1, transient local | the terrain, published once: latched, one publisher |
| `robot_description` | std_msgs/String | reliable, keep last 1, transient local | the ROS convention (robot_state_publisher) |
| `joint_commands` | trajectory_msgs/JointTrajectory | reliable, keep last 10 | no set-point may be lost silently |
| `atomic_action` | std_msgs/Int32 | reliable, keep last 100 | the executor takes every waiting id each callback and queues them; what a burst overwrites in DDS before that is counted from the publisher's sequence numbers (`lost` on action_status; issue 15, item 14) |
| `action_status` | std_msgs/String | reliable, keep last 100 | every event counts (the planner waits for `done`) |
| `plan` | std_msgs/String | reliable, keep last 1, transient local | a late subscriber gets the current plan |
| `planner_status` | std_msgs/String | reliable, keep last 10 | progress |
| `/diagnostics` | diagnostic_msgs/DiagnosticArray | reliable, keep last 10 | physics blow-ups and resets |
"""
from __future__ import annotations

import array
import faulthandler
import math
import sys
from typing import Any, Callable

import numpy as np
import rclpy
import yaml
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Pose, PoseArray
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from snake_msgs_json import PayloadError, read_yaml_file
from snake_sim_node.core.config import ConfigError
from snake_sim_node.core.node_params import IMPLICIT, node_parameters
from snake_sim_node.ros import shutdown

NAMESPACE = "snake"
SIM_DIAGNOSTIC_NAME = "snake/sim_node"   # its /diagnostics status: blow-ups, and every reset (values: event=reset)
FRAME = "world"


def _qos(depth: int, latched: bool = False, reliable: bool = True) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


QOS = {
    "/clock": _qos(1, reliable=False),
    "joint_states": _qos(10),
    "body_poses": _qos(10),
    "markers": _qos(1, latched=True),
    "terrain_markers": _qos(1, latched=True),
    "robot_description": _qos(1, latched=True),
    "joint_commands": _qos(10),
    "atomic_action": _qos(100),
    "action_status": _qos(100),
    "plan": _qos(1, latched=True),
    "planner_status": _qos(10),
    "/diagnostics": _qos(10),
}
# A joint command larger than this (serialized) is refused before it is decoded: a whole action in trajectory
# mode is ~30 points (~5 kB); 2 MiB is ~12,000 points of 18 positions.
MAX_COMMAND_BYTES = 2 * 1024 * 1024


# --- parameters -----------------------------------------------------------------------------------------
def declare_parameters(node, name: str) -> None:
    """Declare every parameter of `/snake/<name>` on `node` as config/snake_params.yaml and its schema say
    (snake_sim_node.core.node_params: the one source of defaults, descriptions, ranges, read-only flags)."""
    for spec in node_parameters(name).values():
        if spec.name in IMPLICIT:
            continue
        descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
        if spec.choices is not None:
            descriptor.additional_constraints = f"one of: {', '.join(spec.choices)}"
        if spec.minimum is not None and spec.type == "integer":
            descriptor.integer_range = [IntegerRange(from_value=int(spec.minimum), to_value=int(spec.maximum))]
        elif spec.minimum is not None and spec.type == "number":
            descriptor.floating_point_range = [FloatingPointRange(from_value=float(spec.minimum),
                                                                  to_value=float(spec.maximum))]
        node.declare_parameter(spec.name, spec.default, descriptor)


# --- start-up and shutdown -----------------------------------------------------------------------------
# rclpy's own signal handler shuts the context down from its signal thread, at any moment: a timer, a
# background thread or the sim's run loop then publishes on an invalid context (RCLError tracebacks, exit 1,
# "Failed to publish log message to rosout"). Our nodes instead start rclpy without its handlers and let
# SIGINT and SIGTERM set a flag (snake_sim_node.ros.shutdown: nothing is ever raised asynchronously); spin()
# and the run loops look at it between two short waits, and main() destroys the node (which stops its
# threads first) and calls rclpy.try_shutdown(): a deterministic order, the context valid until the end.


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
               stop_bound: float = shutdown.STOP_BOUND_S) -> Any:
    """The first half of a node's main(): rclpy started (`init`) and the node made. When it cannot start,
    rclpy is shut down and the exit code comes back instead of a node: 2 with one line on stderr for a bad
    parameter or config, 0 for a Ctrl-C / SIGTERM before the node was to be made. From a signal on, the
    process has `stop_bound` s to stop (shutdown.exit_within): a stuck DDS call never keeps a node alive."""
    shutdown.exit_within(stop_bound, name)
    faulthandler.enable(all_threads=True)   # a crash inside a C library (SIGSEGV) leaves every thread's stack in the log
    try:
        init(args)   # SIGINT / SIGTERM from here (or since snake_cli.main's start): the stop flag
        if shutdown.requested():   # during the imports or rclpy's start: the node is not made
            rclpy.try_shutdown()
            return 0
        return make_node()   # (a signal while it is made: main()'s spin returns at once, the node is destroyed)
    except STARTUP_ERRORS as exc:
        rclpy.try_shutdown()
        return startup_error(name, exc)


# --- time -----------------------------------------------------------------------------------------------
def to_time(seconds: float) -> Time:
    """A builtin_interfaces Time of seconds (rounded to ns)."""
    ns = int(round(seconds * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def from_time(stamp: Time | Duration) -> float:
    """Seconds of a Time or Duration message."""
    return stamp.sec + stamp.nanosec * 1e-9


def to_duration(seconds: float) -> Duration:
    """A builtin_interfaces Duration of seconds (rounded to ns)."""
    ns = int(round(seconds * 1e9))
    return Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


# --- joint states and commands --------------------------------------------------------------------------
def joint_state(names: list[str], positions: np.ndarray, velocities: np.ndarray, stamp: float,
                reuse: JointState | None = None) -> JointState:
    """A JointState; `reuse` (a previous result) is updated in place (rclpy message constructors are slow)."""
    msg = reuse if reuse is not None else JointState()
    msg.header.stamp = to_time(stamp)
    if reuse is None:
        msg.name = names
    msg.position = array.array("d", np.asarray(positions, dtype=float).tobytes())
    msg.velocity = array.array("d", np.asarray(velocities, dtype=float).tobytes())
    return msg


def joint_state_positions(msg: JointState, names: list[str]) -> np.ndarray | None:
    """The positions of `names` from a JointState (any order), or None when one is missing or non-finite."""
    index = {n: i for i, n in enumerate(msg.name)}
    if len(msg.position) != len(msg.name) or any(n not in index for n in names):
        return None
    q = np.array([msg.position[index[n]] for n in names], dtype=float)
    return q if np.all(np.isfinite(q)) else None


def joint_trajectory(names: list[str], positions: np.ndarray, times: np.ndarray, start: float | None) -> JointTrajectory:
    """A JointTrajectory; start None leaves the stamp zero (JTC: start now)."""
    msg = JointTrajectory()
    if start is not None:
        msg.header.stamp = to_time(start)
    msg.joint_names = names
    points = []
    for row, t in zip(np.asarray(positions, dtype=float), times):
        point = JointTrajectoryPoint()
        point.positions = array.array("d", row.tobytes())
        point.time_from_start = to_duration(float(t))
        points.append(point)
    msg.points = points
    return msg


def trajectory_fields(msg: JointTrajectory) -> tuple[list[str], list[float], list[list[float]], list[list[float]], float | None]:
    """(joint names, times, positions, velocities, start stamp or None for zero) of a JointTrajectory."""
    stamp = msg.header.stamp
    start = None if stamp.sec == 0 and stamp.nanosec == 0 else from_time(stamp)
    return (list(msg.joint_names), [from_time(p.time_from_start) for p in msg.points],
            [list(p.positions) for p in msg.points], [list(p.velocities) for p in msg.points], start)


# --- poses and markers ----------------------------------------------------------------------------------
def pose_array(positions: np.ndarray, quats: np.ndarray, stamp: float, reuse: PoseArray | None = None) -> PoseArray:
    """A PoseArray in frame `world`; `reuse` (a previous result of the same size) is updated in place,
    which saves building 10 Pose objects per tick (rclpy message constructors are slow)."""
    msg = reuse if reuse is not None and len(reuse.poses) == len(positions) else PoseArray(poses=[Pose() for _ in positions])
    msg.header.stamp = to_time(stamp)
    msg.header.frame_id = FRAME
    for pose, p, q in zip(msg.poses, positions.tolist(), quats.tolist()):
        _set_pose(pose, p, q)
    return msg


def _set_pose(pose: Pose, p, q) -> None:
    pose.position.x, pose.position.y, pose.position.z = p
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q


def pose_array_positions(msg: PoseArray) -> np.ndarray:
    """(n, 3) positions of a PoseArray's poses."""
    return np.array([[p.position.x, p.position.y, p.position.z] for p in msg.poses], dtype=float)


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of x, y, z, w quaternions (row-wise)."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz], axis=-1)


# A body's capsule lies along its local x; a Marker cylinder along its z: rotate +90 deg about y.
_X_TO_Z = np.array([0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)])


def _marker(ns: int | str, mid: int, kind: int, stamp: float, position, orientation, scale, rgba) -> Marker:
    m = Marker()
    m.header.stamp = to_time(stamp)
    m.header.frame_id = FRAME
    m.ns, m.id, m.type, m.action = str(ns), mid, kind, Marker.ADD
    m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in position)
    m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z, m.pose.orientation.w = (float(v) for v in orientation)
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in scale)
    m.color.r, m.color.g, m.color.b, m.color.a = rgba
    m.frame_locked = False
    return m


def body_markers(positions: np.ndarray, quats: np.ndarray, length: float, half_width: float, stamp: float,
                 reuse: MarkerArray | None = None, shape: str = "box") -> MarkerArray:
    """One box (or cylinder, for capsule bodies) per body, the head red, namespace 'bodies'; `reuse` is
    updated in place (poses, stamps)."""
    box = shape == "box"
    orientations = np.asarray(quats, dtype=float) if box else quat_multiply(quats, _X_TO_Z)
    if reuse is not None and len(reuse.markers) == len(positions):
        t = to_time(stamp)
        for m, p, q in zip(reuse.markers, positions.tolist(), orientations.tolist()):
            m.header.stamp = t
            _set_pose(m.pose, p, q)
        return reuse
    kind, scale = (Marker.CUBE, (length, 2 * half_width, 2 * half_width)) if box else \
        (Marker.CYLINDER, (2 * half_width, 2 * half_width, length))
    markers = [_marker("bodies", i, kind, stamp, p, q, scale,
                       (0.9, 0.2, 0.1, 1.0) if i == 0 else (0.2, 0.6, 0.2, 1.0))
               for i, (p, q) in enumerate(zip(positions, orientations))]
    return MarkerArray(markers=markers)


def terrain_markers(terrain, stamp: float) -> MarkerArray:
    """The ground and every rock as boxes, namespace 'terrain' (published once, latched)."""
    markers = [_marker("terrain", 0, Marker.CUBE, stamp, (0.0, 1.0, -0.005), (0, 0, 0, 1), (4.0, 6.0, 0.01),
                       (0.55, 0.5, 0.45, 1.0))]
    for i, rock in enumerate(terrain.rocks, start=1):
        half = rock.yaw / 2
        markers.append(_marker("terrain", i, Marker.CUBE, stamp, (rock.x, rock.y, rock.height / 2),
                               (0.0, 0.0, math.sin(half), math.cos(half)), (rock.size_x, rock.size_y, rock.height),
                               (0.45, 0.42, 0.4, 1.0)))
    return MarkerArray(markers=markers)
