"""Joint trajectories as ros2_control's joint_trajectory_controller takes them, without ROS: validation of a
received trajectory and a follower that samples it at the simulator's control ticks. Pure numpy.

Semantics (JTC): a one-point trajectory with time_from_start 0 is a set-point now; a many-point one is
followed over its time_from_start (linear interpolation of positions, from the held targets at its start
to the first point); a new trajectory replaces the running one; an empty one cancels (hold)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from snake_sim_node.core.limits import infeasible_pairs
from snake_sim_node.core.robot import RobotModel

MAX_POINTS = 100_000          # a whole action is ~30 points; anything near this is an error
TIME_EPS = 1e-9               # s: a sample this close to a point's time is that point


class TrajectoryError(ValueError):
    """A received trajectory is malformed or commands something the robot must not do."""


@dataclass(frozen=True)
class Trajectory:
    """A validated trajectory over a subset of the robot's joints (indices into RobotModel.joint_names)."""

    joints: np.ndarray          # (J,) int indices
    times: np.ndarray           # (P,) s from the start, non-decreasing from >= 0, strictly increasing
    positions: np.ndarray       # (P, J)
    start: float | None         # clock time of time_from_start 0; None = when received

    @property
    def duration(self) -> float:
        """Seconds from the start to the last point (0 when empty)."""
        return float(self.times[-1]) if len(self.times) else 0.0

    @property
    def empty(self) -> bool:
        """True when the trajectory has no points."""
        return len(self.times) == 0


def validate(joint_names: Sequence[str], times: Sequence[float], positions: Sequence[Sequence[float]],
             velocities: Sequence[Sequence[float]], robot: RobotModel, start: float | None = None,
             tolerance: float = 1e-6, accelerations: Sequence[Sequence[float]] = (),
             efforts: Sequence[Sequence[float]] = ()) -> Trajectory:
    """Check a received trajectory and return it in index form; TrajectoryError names the first problem.
    Velocities, accelerations and efforts (the simulator follows positions only) must each be empty or one per
    joint at every point, and finite, as trajectory_msgs/JointTrajectoryPoint says."""
    names = list(joint_names)
    known = {n: i for i, n in enumerate(robot.joint_names)}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise TrajectoryError(f"unknown joint name(s) {unknown[:3]}: expected names of {robot.joint_names[0]}..{robot.joint_names[-1]}")
    if len(set(names)) != len(names):
        raise TrajectoryError("duplicate joint names")
    if len(times) != len(positions):
        raise TrajectoryError(f"{len(times)} times for {len(positions)} points")
    if len(positions) > MAX_POINTS:
        raise TrajectoryError(f"{len(positions)} points exceed the limit of {MAX_POINTS}")
    if not positions:
        return Trajectory(np.zeros(0, dtype=int), np.zeros(0), np.zeros((0, 0)), start)
    if not names:
        raise TrajectoryError("points given but no joint names")
    for k, (row, vel) in enumerate(zip(positions, velocities)):
        if len(row) != len(names):
            raise TrajectoryError(f"point {k}: {len(row)} positions for {len(names)} joints")
        if len(vel) not in (0, len(names)):
            raise TrajectoryError(f"point {k}: {len(vel)} velocities for {len(names)} joints")
    for what, rows in (("accelerations", accelerations), ("efforts", efforts)):
        for k, row in enumerate(rows):
            if len(row) not in (0, len(names)):
                raise TrajectoryError(f"point {k}: {len(row)} {what} for {len(names)} joints")
    q = np.asarray(positions, dtype=float).reshape(len(positions), len(names))
    t = np.asarray(times, dtype=float)
    vel_values = np.asarray([v for rows in (velocities, accelerations, efforts) for row in rows for v in row], dtype=float)
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(t)) and np.all(np.isfinite(vel_values))):
        raise TrajectoryError("non-finite number (NaN or infinity) in the trajectory")
    if start is not None and not np.isfinite(start):
        raise TrajectoryError("non-finite start stamp")
    if t[0] < 0 or np.any(np.diff(t) <= 0):
        raise TrajectoryError("time_from_start must be >= 0 and strictly increasing")
    if len(t) > 1 and t[0] <= 0:
        raise TrajectoryError("a many-point trajectory's first point must have time_from_start > 0")
    worst = float(np.max(np.abs(q)))
    if worst > robot.joint_limit + tolerance:
        raise TrajectoryError(f"target {worst:.3f} rad beyond the joint limit {robot.joint_limit:.3f} rad")
    idx = np.array([known[n] for n in names], dtype=int)
    if len(idx) == robot.joint_count:   # a whole configuration: it must be feasible as it is
        full = np.zeros((len(q), robot.joint_count))
        full[:, idx] = q
        bad = [k for k in range(len(full)) if infeasible_pairs(full[k], robot).any()]
        if bad:
            raise TrajectoryError(f"point {bad[0]}: a joint pair has pitch and yaw both near their limits (infeasible)")
    return Trajectory(idx, t, q, start)


class TrajectoryFollower:
    """The running trajectory of a simulated joint controller: what the targets are at a clock time."""

    def __init__(self, joint_count: int):
        self.joint_count = joint_count
        self.active: Trajectory | None = None
        self._origin = np.zeros(joint_count)   # the held targets when the trajectory started
        self._start = 0.0

    def replace(self, trajectory: Trajectory, held: np.ndarray, now: float) -> None:
        """A new trajectory replaces the running one (empty: cancel and hold `held`)."""
        if trajectory.empty:
            self.active = None
            return
        self.active = trajectory
        self._origin = np.asarray(held, dtype=float).copy()
        self._start = now if trajectory.start is None else float(trajectory.start)

    def cancel(self) -> None:
        """Drop the active trajectory: the held targets apply from now on."""
        self.active = None

    def targets(self, held: np.ndarray, t: float) -> np.ndarray:
        """The targets at clock time t (held targets where the trajectory does not say)."""
        out = np.asarray(held, dtype=float).copy()
        traj = self.active
        if traj is None:
            return out
        elapsed = t - self._start
        times, q = traj.times, traj.positions
        if elapsed >= times[-1] - TIME_EPS:
            row = q[-1]
        else:
            k = int(np.searchsorted(times, elapsed - TIME_EPS))   # first point at or after `elapsed`
            if abs(times[k] - elapsed) <= TIME_EPS:
                row = q[k]
            else:
                t0, q0 = (0.0, self._origin[traj.joints]) if k == 0 else (times[k - 1], q[k - 1])
                if elapsed <= t0:        # a stamp in the future: not started yet
                    return out
                w = (elapsed - t0) / (times[k] - t0)
                row = q0 + w * (q[k] - q0)
        out[traj.joints] = row
        return out

    def finished(self, t: float) -> bool:
        """True when no trajectory is active or clock time t is past its last point."""
        return self.active is None or t - self._start >= self.active.times[-1] - TIME_EPS
