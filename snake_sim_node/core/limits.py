"""Joint limits and the paper's infeasible configurations (pitch and yaw of a pair both near a limit)."""
from __future__ import annotations

import numpy as np

from snake_sim_node.core.robot import RobotModel


def infeasible_pairs(angles: np.ndarray, robot: RobotModel) -> np.ndarray:
    """Boolean per joint pair: both |pitch| and |yaw| beyond infeasible_fraction of the limit."""
    pairs = np.asarray(angles, dtype=float).reshape(-1, 2)
    threshold = robot.infeasible_fraction * robot.joint_limit
    return np.all(np.abs(pairs) > threshold, axis=1)


def make_feasible(angles: np.ndarray, robot: RobotModel) -> np.ndarray:
    """Clamp to the joint limits, then, in every infeasible pair, bring the joint with the smaller
    magnitude back to the infeasibility threshold; non-finite values become 0. Returns a new array of the
    input's shape: one joint vector (J,) or a stream of them (..., J), each row treated alone (the rows of a
    stream give exactly the values one call per row gives: every operation is elementwise or per pair)."""
    q = np.asarray(angles, dtype=float)
    shape = q.shape
    if not np.isfinite(q).all():     # nan_to_num only when needed: it costs more than the rest (issue 13)
        q = np.nan_to_num(q, nan=0.0, posinf=0.0, neginf=0.0)
    q = np.clip(q, -robot.joint_limit, robot.joint_limit).reshape(-1, 2)   # clip returns a new array
    threshold = robot.infeasible_fraction * robot.joint_limit
    bad = np.all(np.abs(q) > threshold, axis=1)
    if bad.any():
        rows = np.nonzero(bad)[0]
        smaller = np.argmin(np.abs(q[rows]), axis=1)
        q[rows, smaller] = np.sign(q[rows, smaller]) * threshold
    return q.reshape(shape)


def within_limits(angles: np.ndarray, robot: RobotModel, tolerance: float = 1e-9) -> bool:
    """True when every angle is finite, inside the limits and no pair is infeasible."""
    q = np.asarray(angles, dtype=float)
    return bool(np.all(np.isfinite(q)) and np.all(np.abs(q) <= robot.joint_limit + tolerance)
                and not infeasible_pairs(q, robot).any())
