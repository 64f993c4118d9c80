"""The twin: a World of the planner's model set to a robot's *measured* state, served as a clone snapshot.

`sim/snapshot` copies the executing simulator's exact PyBullet state, which a physical robot (or a
simulator that is not the planner's model) does not have. What a robot driver publishes is 18 joint
angles (`/snake/joint_states`) and 10 body poses (`/snake/body_poses`). `twin_world` builds a fresh
World of the package's model and puts it in that state:

- the joints are reset to the measured angles (`resetJointState`), which fixes the bodies relative to
  the head;
- the base pose is reconciled from all 10 body poses, not from the head's alone: the chain of the
  joint angles is fitted rigidly (least squares, Kabsch) onto three marker points per body (its centre
  and two points along its y and z axes, so a straight snake's roll is still determined); with pose
  noise of sigma 5 mm the fit averages it over the bodies instead of inheriting the head's;
- what the fit leaves over is the consistency check: a body farther than `tolerance_m` from where its
  neighbours and the joint angles put it fails the measurement (one line, naming the body).

Velocities (`TwinSettings.velocities`): **zero by default**, `"estimate"` on request (finite differences of
the last two measurements: joint rates, the head's linear and angular velocity). Measured (tests/test_twin.py,
docs/ros_graph.md "twin_node"): a snake is *not* at rest at an action's end (up to 1.2 rad/s of joint rate,
0.3 m/s at the head in the cases measured). From exact measurements, the next action's bodies end within
1-5 mm of the source's with estimated velocities but up to 146 mm off with zero (a snake falling off a rock
at the snapshot; mid-gait on rubble 9000, 296 mm with zero against 11 mm with the estimate). With the reality gap's measurement noise (0.01 rad, 5 mm, at the 60 Hz topic rate: ~0.85 rad/s
and ~0.4 m/s of velocity noise) the estimate is the worse one by far: 27-639 mm after one action against 4-148 mm
with zero. A physical robot's measurements are noisy, so zero is the default; the receding horizon's
next snapshot corrects what a zero velocity got wrong.

The motor targets are set to the measured angles (the twin does not see the commands), the episode start
(`start_positions`, from which y_min is measured) is the caller's (twin_node keeps the first measurement
it accepted, or the one taken on `twin/begin_episode`)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from snake_sim_node.core.clone import snapshot
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.world import World

VELOCITY_CHOICES = ("zero", "estimate")


class MeasurementError(ValueError):
    """A measurement the twin cannot be built from (stale, missing, non-finite, wrong size, inconsistent):
    the message is one line that says which and why."""


@dataclass(frozen=True)
class JointReading:
    """One /snake/joint_states message: stamp (s), joint names and their angles (rad), in the message's order."""

    stamp: float
    names: tuple[str, ...]
    angles: tuple[float, ...]


@dataclass(frozen=True)
class PoseReading:
    """One /snake/body_poses message: stamp (s), body centres (x, y, z) and orientations (x, y, z, w), head first."""

    stamp: float
    positions: tuple[tuple[float, ...], ...]
    orientations: tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class Measurement:
    """The latest joint and pose readings (None: not received yet)."""

    joints: JointReading | None
    poses: PoseReading | None


@dataclass(frozen=True)
class TwinSettings:
    """How old a measurement may be, how far a body may be from its chain, which velocities the twin gets."""

    max_age_s: float = 0.5
    tolerance_m: float = 0.03
    velocities: str = "zero"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_age_s) and self.max_age_s > 0):
            raise ValueError(f"twin max_age_s must be a positive number of seconds, got {self.max_age_s!r}")
        if not (math.isfinite(self.tolerance_m) and self.tolerance_m > 0):
            raise ValueError(f"twin tolerance_m must be a positive number of metres, got {self.tolerance_m!r}")
        if self.velocities not in VELOCITY_CHOICES:
            raise ValueError(f"twin velocities must be one of {', '.join(VELOCITY_CHOICES)}, got {self.velocities!r}")


@dataclass(frozen=True)
class CheckedState:
    """A measurement that passed the checks, in the model's joint order."""

    joint_stamp: float
    pose_stamp: float
    angles: np.ndarray        # (joints,)
    positions: np.ndarray     # (bodies, 3)
    quats: np.ndarray         # (bodies, 4), normalised


def _array(values: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise MeasurementError(f"{what} is not a list of numbers") from None
    if array.shape != shape:
        raise MeasurementError(f"{what} has shape {array.shape}, the model needs {shape}")
    if not np.isfinite(array).all():
        raise MeasurementError(f"{what} has a NaN or infinite value")
    return array


def check_measurement(measurement: Measurement, robot: Any, now: float, settings: TwinSettings) -> CheckedState:
    """The measurement in the model's joint order, or MeasurementError with the one-line reason: missing,
    stale (older than settings.max_age_s at `now`, same clock as the stamps), NaN / inf, wrong lengths or
    names, a zero quaternion. (The consistency of bodies and joints is checked by twin_world's fit.)"""
    joints, poses = measurement.joints, measurement.poses
    if joints is None:
        raise MeasurementError("no joint_states received yet")
    if poses is None:
        raise MeasurementError("no body_poses received yet")
    for name, stamp in (("joint_states", joints.stamp), ("body_poses", poses.stamp)):
        if not math.isfinite(stamp):
            raise MeasurementError(f"{name} has a non-finite stamp")
        age = now - stamp
        if age > settings.max_age_s:
            raise MeasurementError(f"{name} is stale: {age:.3f} s old (max_age_s {settings.max_age_s:g})")
        if age < -settings.max_age_s:
            raise MeasurementError(f"{name} is stamped {-age:.3f} s in the future (max_age_s {settings.max_age_s:g})")
    names = list(joints.names)
    if len(names) != len(joints.angles):
        raise MeasurementError(f"joint_states has {len(names)} names and {len(joints.angles)} positions")
    if len(set(names)) != len(names):
        raise MeasurementError("joint_states names a joint twice")
    missing = [n for n in robot.joint_names if n not in names]
    if missing:
        raise MeasurementError(f"joint_states lacks {len(missing)} of the model's joints (first: {missing[0]})")
    raw = _array(joints.angles, (len(names),), "joint_states positions")
    angles = raw[[names.index(n) for n in robot.joint_names]]
    positions = _array(poses.positions, (robot.body_count, 3), "body_poses positions")
    quats = _array(poses.orientations, (robot.body_count, 4), "body_poses orientations")
    norms = np.linalg.norm(quats, axis=1)
    if (norms < 1e-6).any():
        raise MeasurementError(f"body_poses orientation of body_{int(np.argmin(norms))} is a zero quaternion")
    return CheckedState(float(joints.stamp), float(poses.stamp), angles, positions, quats / norms[:, None])


# --- rotations (quaternions x, y, z, w as PyBullet has them) ----------------------------------------------
def _matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _quat(m: np.ndarray) -> np.ndarray:
    """The unit quaternion of a rotation matrix (Shepperd's method)."""
    trace = np.trace(m)
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0, 0.0, 0.0, (m[k, j] - m[j, k]) / s]
        q[i] = 0.25 * s
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def angular_velocity(q_prev: np.ndarray, q: np.ndarray, dt: float) -> np.ndarray:
    """The world-frame angular velocity (rad/s) that turns q_prev into q in dt seconds."""
    dq = _quat_mul(q, q_prev * np.array([-1.0, -1.0, -1.0, 1.0]))
    if dq[3] < 0:
        dq = -dq
    sin_half = float(np.linalg.norm(dq[:3]))
    if sin_half < 1e-12:
        return np.zeros(3)
    angle = 2.0 * math.atan2(sin_half, dq[3])
    return dq[:3] / sin_half * angle / dt


def _markers(positions: np.ndarray, quats: np.ndarray, arm: float) -> np.ndarray:
    """Three points per body: its centre and one `arm` along each of its y and z axes."""
    points = []
    for p, q in zip(positions, quats):
        m = _matrix(q)
        points += [p, p + arm * m[:, 1], p + arm * m[:, 2]]
    return np.asarray(points)


def _rigid_fit(source: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) minimising |R source + t - target|^2 over the points (Kabsch, no reflection)."""
    cs, ct = source.mean(axis=0), target.mean(axis=0)
    u, _, vt = np.linalg.svd((source - cs).T @ (target - ct))
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, ct - r @ cs


@dataclass(frozen=True)
class TwinFit:
    """How well the model's chain fits the measured bodies: per-body distance of the centre (m)."""

    residuals_m: tuple[float, ...]
    velocities: str

    @property
    def max_m(self) -> float:
        """The largest body residual (m)."""
        return max(self.residuals_m)

    def to_dict(self) -> dict[str, Any]:
        """The snapshot's `twin` record."""
        return {"max_residual_m": self.max_m, "rms_residual_m": float(np.sqrt(np.mean(np.square(self.residuals_m)))),
                "velocities": self.velocities}


def twin_world(spec: WorldSpec, state: CheckedState, settings: TwinSettings,
               start_positions: np.ndarray | None = None, previous: CheckedState | None = None) -> tuple[World, TwinFit]:
    """A World of `spec` (the planner's model) in the measured `state` and the fit's residuals; MeasurementError
    (the world closed) when a body is farther than settings.tolerance_m from where the chain puts it.
    `start_positions`: the episode start for y_min (default: the measured bodies). `previous`: the measurement
    before, for settings.velocities == "estimate" (without one, or with no time between them, zero)."""
    world = World(spec)
    try:
        fit = _set_state(world, state, settings, previous)
        world.targets = state.angles.copy()
        world.apply_targets()
        world.start_positions = (np.asarray(start_positions, dtype=float).copy() if start_positions is not None
                                 else world.body_positions())
        stamp = max(state.joint_stamp, state.pose_stamp, 0.0)
        world.sim_time = stamp
        world.steps = int(round(stamp / spec.physics.time_step))
        return world, fit
    except BaseException:
        world.close()
        raise


def _set_state(world: World, state: CheckedState, settings: TwinSettings, previous: CheckedState | None) -> TwinFit:
    c, snake = world.client, world.snake
    joint_rates = np.zeros(len(world.joint_ids))
    linear, angular = np.zeros(3), np.zeros(3)
    used = "zero"
    if settings.velocities == "estimate" and previous is not None:
        dt_joints, dt_poses = state.joint_stamp - previous.joint_stamp, state.pose_stamp - previous.pose_stamp
        if dt_joints > 0 and dt_poses > 0:
            joint_rates = (state.angles - previous.angles) / dt_joints
            linear = (state.positions[0] - previous.positions[0]) / dt_poses
            angular = angular_velocity(previous.quats[0], state.quats[0], dt_poses)
            used = "estimate"
    for joint, angle, rate in zip(world.joint_ids, state.angles, joint_rates):
        c.resetJointState(snake, joint, float(angle), float(rate))
    # the chain of the joint angles with the head where it was measured, then fitted onto every body
    c.resetBasePositionAndOrientation(snake, state.positions[0].tolist(), state.quats[0].tolist())
    chain_positions, chain_quats = world.body_poses()
    arm = world.robot.body_length / 2
    r, t = _rigid_fit(_markers(chain_positions, chain_quats, arm), _markers(state.positions, state.quats, arm))
    base_position = r @ chain_positions[0] + t
    base_quat = _quat_mul(_quat(r), chain_quats[0])
    c.resetBasePositionAndOrientation(snake, base_position.tolist(), (base_quat / np.linalg.norm(base_quat)).tolist())
    c.resetBaseVelocity(snake, linear.tolist(), angular.tolist())
    fitted = world.body_positions()
    residuals = np.linalg.norm(fitted - state.positions, axis=1)
    worst = int(np.argmax(residuals))
    if residuals[worst] > settings.tolerance_m:
        raise MeasurementError(
            f"inconsistent measurement: body_{worst} is {residuals[worst] * 1000:.1f} mm from where the other bodies "
            f"and the joint angles put it (tolerance {settings.tolerance_m * 1000:.1f} mm)")
    return TwinFit(tuple(float(v) for v in residuals), used)


def twin_snapshot(spec: WorldSpec, measurement: Measurement, now: float, settings: TwinSettings,
                  start_positions: np.ndarray | None = None,
                  previous: Measurement | None = None) -> dict[str, Any]:
    """The clone snapshot (snake_msgs_json schema `snapshot`, the one sim/snapshot serves) of the model `spec`
    set to `measurement`, with a `twin` record (source measured, stamps, fit residuals, velocities);
    MeasurementError with the one-line reason when the measurement cannot be used."""
    state = check_measurement(measurement, spec.robot, now, settings)
    before = None
    if previous is not None and settings.velocities == "estimate":
        try:
            # (its age is not checked: it is the one before the current, which passed)
            stamps = [r.stamp for r in (previous.joints, previous.poses) if r is not None]
            before = check_measurement(previous, spec.robot, max(stamps, default=now), settings)
        except MeasurementError:
            before = None
    world, fit = twin_world(spec, state, settings, start_positions, before)
    try:
        data = snapshot(world)
    finally:
        world.close()
    data["twin"] = {"source": "measured", "joint_stamp": state.joint_stamp, "pose_stamp": state.pose_stamp,
                    **fit.to_dict()}
    return data


def measurement_of(world: World, stamp: float | None = None, joint_names: Sequence[str] | None = None) -> Measurement:
    """What a robot driver would publish about `world` now (its body poses and joint angles), stamped with
    its sim time: the twin's input in tests and in the in-process traversal."""
    stamp = world.sim_time if stamp is None else stamp
    positions, quats = world.body_poses()
    names = tuple(joint_names or world.robot.joint_names)
    by_name = dict(zip(world.robot.joint_names, world.joint_angles().tolist()))
    return Measurement(JointReading(stamp, names, tuple(by_name[n] for n in names)),
                       PoseReading(stamp, tuple(map(tuple, positions.tolist())), tuple(map(tuple, quats.tolist()))))
