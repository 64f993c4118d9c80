"""Message <-> numpy conversions of the nodes: time stamps, joint states and commands, body poses, markers."""
from __future__ import annotations

import array
import math

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Pose, PoseArray
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
from visualization_msgs.msg import Marker, MarkerArray

from snake_ros.graph_names import FRAME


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

