"""The straightforward code that issue 13's optimisations replaced, frozen verbatim (commit 8924ac2), as the
reference the optimised paths must equal bit for bit (tests/test_speed.py) and the "old path" that
bench/physics.py times beside the new one in the same run. Not used by the package's own code: it lives here
so that the tests and the benchmarks share it without importing each other."""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from snake_sim_node.core.actions import ActionSet, AtomicAction, Gait
from snake_sim_node.core.expansion import axis_mask, smoothstep, tick_count
from snake_sim_node.core.robot import AXES, RobotModel

NO_OP_TOLERANCE = 5e-3


def make_feasible(angles: np.ndarray, robot: RobotModel) -> np.ndarray:
    """Clamp to the joint limits, then, in every infeasible pair, bring the joint with the smaller
    magnitude back to the infeasibility threshold; non-finite values become 0. Returns a new array."""
    q = np.nan_to_num(np.asarray(angles, dtype=float), nan=0.0, posinf=0.0, neginf=0.0)
    q = np.clip(q, -robot.joint_limit, robot.joint_limit).reshape(-1, 2).copy()
    threshold = robot.infeasible_fraction * robot.joint_limit
    bad = np.all(np.abs(q) > threshold, axis=1)
    if bad.any():
        rows = np.nonzero(bad)[0]
        smaller = np.argmin(np.abs(q[rows]), axis=1)
        q[rows, smaller] = np.sign(q[rows, smaller]) * threshold
    return q.reshape(-1)



def gait_angles(gait: Gait, t: float, direction: int, pair_count: int) -> np.ndarray:
    """The gait equation at time t for all 2 * pair_count joints (pitch/yaw alternating)."""
    n = np.arange(2 * pair_count, dtype=float)   # module index along the body
    phase = gait.spatial_frequency * n - direction * gait.temporal_frequency * t
    is_yaw = (np.arange(2 * pair_count) % 2) == 1
    amplitude = np.where(is_yaw, gait.yaw_amplitude, gait.pitch_amplitude)
    offset = np.where(is_yaw, gait.yaw_offset, gait.pitch_offset)
    return offset + amplitude * np.sin(phase + np.where(is_yaw, gait.phase_offset, 0.0))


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
        targets = np.stack([gait_angles(gait, t0 + (t1 - t0) * sk, direction, pairs) for sk in s])
        targets += np.outer(1.0 - blend, start_offset)
    else:  # guarded by ActionSet loading
        raise ValueError(f"unknown expansion kind {action.kind!r}")
    return np.stack([make_feasible(row, robot) for row in targets])


def no_op_actions(world: Any, candidates: Sequence[int]) -> set[int]:
    """The SVM ranker's no-op test as it was: one expansion per candidate, one make_feasible per row."""
    spec = world.spec
    angles = world.joint_angles()
    out = set()
    for c in candidates:
        targets = expand(angles, spec.actions.get(int(c)), spec.robot, spec.actions, spec.physics.control_rate)
        if float(np.max(np.abs(targets - angles))) < NO_OP_TOLERANCE:
            out.add(int(c))
    return out


def terrain_height(terrain: Any, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
    """Terrain.height as it was: one rock at a time."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    x, y = np.broadcast_arrays(x, y)
    h = np.zeros(x.shape)
    for rock in terrain.rocks:
        c, s = np.cos(rock.yaw), np.sin(rock.yaw)
        dx, dy = x - rock.x, y - rock.y
        u = c * dx + s * dy      # into the rock's own frame
        v = -s * dx + c * dy
        inside = (np.abs(u) <= rock.size_x / 2) & (np.abs(v) <= rock.size_y / 2)
        h = np.where(inside, np.maximum(h, rock.height), h)
    return h


def rate_limited(targets: np.ndarray, wanted: np.ndarray, max_step: float) -> np.ndarray:
    """World.command's servo rate limit as it was (np.clip)."""
    return targets + np.clip(np.asarray(wanted, dtype=float) - targets, -max_step, max_step)


def health_speed(velocities: np.ndarray) -> float:
    """World.check_health's largest body speed as it was (np.linalg.norm)."""
    return float(np.max(np.linalg.norm(velocities, axis=1)))
