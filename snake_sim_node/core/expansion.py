"""Expansion of an atomic action: a pure function of (current joint angles, action) into a timed stream
of joint targets at the control rate. The same expansion drives the simulator, the executor node and a
physical robot, so every target it returns is inside the joint limits and feasible."""
from __future__ import annotations


import numpy as np

from snake_sim_node.core.actions import ActionSet, AtomicAction, Gait
from snake_sim_node.core.limits import make_feasible
from snake_sim_node.core.robot import AXES, RobotModel


def smoothstep(s: np.ndarray) -> np.ndarray:
    """0 -> 1 with zero slope at both ends: joints start and stop without a jerk."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def tick_count(action: AtomicAction, control_rate: float) -> int:
    """Control ticks an action lasts at `control_rate` (at least one)."""
    return max(1, int(round(action.duration * control_rate)))


def gait_angles(gait: Gait, t: float | np.ndarray, direction: int, pair_count: int) -> np.ndarray:
    """The gait equation at time t for all 2 * pair_count joints (pitch/yaw alternating); for an array of
    times (T,), one row per time (T, 2 * pair_count), each row the value of the scalar call."""
    n = np.arange(2 * pair_count, dtype=float)   # module index along the body
    t = np.asarray(t, dtype=float)[..., None] if np.ndim(t) else t
    phase = gait.spatial_frequency * n - direction * gait.temporal_frequency * t
    is_yaw = (np.arange(2 * pair_count) % 2) == 1
    amplitude = np.where(is_yaw, gait.yaw_amplitude, gait.pitch_amplitude)
    offset = np.where(is_yaw, gait.yaw_offset, gait.pitch_offset)
    return offset + amplitude * np.sin(phase + np.where(is_yaw, gait.phase_offset, 0.0))


def axis_mask(axes: list[str], pair_count: int) -> np.ndarray:
    """Boolean mask over the joint vector selecting the named axes."""
    mask = np.zeros(2 * pair_count, dtype=bool)
    for axis in axes:
        mask[AXES.index(axis)::2] = True
    return mask


def expand(current: np.ndarray, action: AtomicAction, robot: RobotModel, actions: ActionSet,
           control_rate: float) -> np.ndarray:
    """Joint targets, shape (ticks, joint_count): row k is the target for control tick k + 1 (time
    (k + 1) / control_rate after the action starts). The last row is where the action ends."""
    q0 = make_feasible(np.asarray(current, dtype=float), robot)
    pairs = robot.pair_count
    ticks = tick_count(action, control_rate)
    s = np.arange(1, ticks + 1, dtype=float) / ticks      # progress of each tick, ending at 1
    p = action.params
    if action.kind == "delta":
        delta = np.zeros(2 * pairs)
        for axis in AXES:
            for joint, value in p.get(axis, {}).items():
                delta[robot.joint_index(joint, axis)] = value
        targets = q0 + np.outer(smoothstep(s), delta)
    elif action.kind == "shift":
        final = q0.copy().reshape(pairs, 2)
        source = q0.reshape(pairs, 2)
        for axis in p["axes"]:
            col = AXES.index(axis)
            if p["toward"] == "tail":   # joint i takes joint i-1's angle; joint 1 is fed
                final[1:, col] = source[:-1, col]
                final[0, col] = source[0, col] if p.get("feed", "keep") == "keep" else 0.0
            else:                       # joint i takes joint i+1's angle; the last joint is fed
                final[:-1, col] = source[1:, col]
                final[-1, col] = source[-1, col] if p.get("feed", "keep") == "keep" else 0.0
        targets = q0 + np.outer(smoothstep(s), final.reshape(-1) - q0)
    elif action.kind == "relax":
        mask = axis_mask(p["axes"], pairs)
        decay = (1.0 - float(p["rate"])) ** np.arange(1, ticks + 1, dtype=float)
        targets = np.tile(q0, (ticks, 1))
        targets[:, mask] = np.outer(decay, q0[mask])
    elif action.kind == "gait":
        gait = actions.gaits[p["name"]]
        direction = int(p["direction"])
        t0 = float(p["start"]) * gait.period
        t1 = float(p["end"]) * gait.period
        start_offset = q0 - gait_angles(gait, t0, direction, pairs)
        blend = smoothstep(s / max(gait.blend, 1e-9))
        targets = gait_angles(gait, t0 + (t1 - t0) * s, direction, pairs)   # one row per tick
        targets += np.outer(1.0 - blend, start_offset)
    else:  # guarded by ActionSet loading
        raise ValueError(f"unknown expansion kind {action.kind!r}")
    return make_feasible(targets, robot)   # row by row, in one call (issue 13: it was one call per row)


def expansion_duration(action: AtomicAction, control_rate: float) -> float:
    """Seconds the expanded stream lasts."""
    return tick_count(action, control_rate) / control_rate


