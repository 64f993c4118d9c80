"""The 94 state features of the paper's section IV-A, computed from body poses and the terrain. Pure numpy.

Order (FEATURE_NAMES spells every entry):
  0..69   for each body i = 0 (head) .. 9 (tail), 7 numbers: its centre position (x, y, z) and its
          quaternion (qx, qy, qz, qw) in the tail body's (body_9) frame. The tail's own entries are always
          (0, 0, 0, 0, 0, 0, 1); they are kept so that the layout is the paper's 10 x 7.
  70..73  the tail body's quaternion (qx, qy, qz, qw) in the world frame: the overall orientation.
  74..83  for each body, its clearance above the terrain under its centre:
          z - h(x, y) - radius, so a body resting on the surface reads about 0 (m).
  84..93  for each body, its clearance relative to the terrain one body width (2 x radius = 0.05 m)
          laterally forward, in world +y (the goal direction): z - h(x, y + 2 radius) - radius. A rock just
          ahead of a body makes this negative.

Every quaternion is made canonical with w >= 0 (q and -q are the same rotation), so equal rotations give
equal features. Quaternions are x, y, z, w, as PyBullet returns them.

Two named feature sets (FEATURE_SETS), a model file says which one it was fit on:
  paper     the 94 above.
  extended  the 94, then what a linear model needs to see a sequence (the paper records "the action which
            led to this state" but does not use it as a feature):
            94..111   joint_<i>_<pitch|yaw>: the 18 joint angles (rad), joint order of the robot;
            112..129  abs_joint_<i>_<pitch|yaw>: their magnitudes (c_pairwise is their sum);
            130..164  previous_action_<a>: one-hot of the action that led to the state (all 0 at the start).
  extended_tier  the extended 165, then where the action falls in the search's tier (a tier-value label
            depends on it: the best last action of a tier is the one that ends it well, e.g. relaxing a bent
            snake; with actions left after it, the best is often one that moves the snake and bends it):
            165       tier_last: 1 when the action to be scored is the last of its tier, else 0;
            166       tier_last_x_bend: tier_last times the sum of the joint magnitudes (c_pairwise, rad).
  extended_tier3  the extended_tier 167, then whether the action is the first of a tier of 3 or more (the
            beam's tier root, whose label needs two more actions: labels of wide-beam collections):
            167       tier_root: 1 when 3 or more actions are left in the tier counting the scored one;
            168       tier_root_x_bend: tier_root times the sum of the joint magnitudes (rad).
  extended_terrain  the extended_tier 167, then the rocks ahead of the snake (the paper's 94 see the ground
            under each body and one body width ahead; a rock 10-30 cm ahead decides whether a gait phase
            started now will climb it), a data column of its own (`terrain_ahead`, TERRAIN_AHEAD_NAMES):
            167..186  body_<i>_rise_<near|far>: for body i, the highest ground in a band ahead of its centre
                      in +y (near: 5-15 cm, far: 15-35 cm, sampled every cm) above the body's underside,
                      h - (z - radius) (m): a rock the body would have to climb reads positive, open ground
                      about 0, ground below a body that is up on a rock negative.
"""
from __future__ import annotations

from typing import Any

import numpy as np

BODY_COUNT = 10
FEATURE_COUNT = 94
_POSE_FIELDS = ("x", "y", "z", "qx", "qy", "qz", "qw")


def _names() -> list[str]:
    names = [f"body_{i}_{f}_tail" for i in range(BODY_COUNT) for f in _POSE_FIELDS]
    names += [f"tail_{f}_world" for f in _POSE_FIELDS[3:]]
    names += [f"body_{i}_clearance" for i in range(BODY_COUNT)]
    names += [f"body_{i}_clearance_ahead" for i in range(BODY_COUNT)]
    return names


FEATURE_NAMES: list[str] = _names()
assert len(FEATURE_NAMES) == FEATURE_COUNT

JOINT_COUNT = 18
PREVIOUS_ACTIONS = 35          # ids 0..34 (stable, config/atomic_actions.yaml)
_JOINTS = [f"joint_{i}_{axis}" for i in range(1, BODY_COUNT) for axis in ("pitch", "yaw")]
FEATURE_SETS: dict[str, list[str]] = {
    "paper": FEATURE_NAMES,
    "extended": FEATURE_NAMES + _JOINTS + [f"abs_{j}" for j in _JOINTS]
    + [f"previous_action_{a}" for a in range(PREVIOUS_ACTIONS)],
}
FEATURE_SETS["extended_tier"] = FEATURE_SETS["extended"] + ["tier_last", "tier_last_x_bend"]
FEATURE_SETS["extended_tier3"] = FEATURE_SETS["extended_tier"] + ["tier_root", "tier_root_x_bend"]
# the bands ahead of a body's centre, in +y (m, inclusive), where terrain_ahead looks for the highest ground
TERRAIN_BANDS: dict[str, tuple[float, float]] = {"near": (0.05, 0.15), "far": (0.15, 0.35)}
TERRAIN_STEP = 0.01     # sample spacing along a band (m): the smallest rock (4 cm) is always hit
TERRAIN_AHEAD_NAMES = [f"body_{i}_rise_{band}" for i in range(BODY_COUNT) for band in TERRAIN_BANDS]
TERRAIN_AHEAD_COUNT = len(TERRAIN_AHEAD_NAMES)
FEATURE_SETS["extended_terrain"] = FEATURE_SETS["extended_tier"] + TERRAIN_AHEAD_NAMES
# the feature sets whose value depends on the actions left in the tier (`remaining`), not only on the state
TIER_AWARE = frozenset({"extended_tier", "extended_tier3", "extended_terrain"})
# the feature sets that need the terrain_ahead column (data collected before it cannot give them)
TERRAIN_AWARE = frozenset({"extended_terrain"})


class FeatureSetError(ValueError):
    """An unknown feature set name."""


def feature_names(feature_set: str) -> list[str]:
    """The names of a feature set, in order."""
    try:
        return FEATURE_SETS[feature_set]
    except KeyError:
        raise FeatureSetError(f"unknown feature set {feature_set!r} (known: {', '.join(FEATURE_SETS)})") from None


def feature_matrix(paper: np.ndarray, joint_angles: np.ndarray, previous_action: np.ndarray,
                   feature_set: str, remaining: np.ndarray | int | None = None,
                   terrain_ahead: np.ndarray | None = None) -> np.ndarray:
    """Rows of a feature set from the paper's 94 (N, 94), joint angles (N, 18), previous actions (N,)
    (-1: none), for a TIER_AWARE set the actions left in the tier counting the scored one (N,) (1: the
    tier's last; None: unknown, read as not the last), and for a TERRAIN_AWARE set the terrain_ahead
    columns (N, 20). Works on one row too (1-D inputs give a 1-D result)."""
    feature_names(feature_set)
    paper = np.asarray(paper, dtype=float)
    single = paper.ndim == 1
    paper = np.atleast_2d(paper)
    if feature_set == "paper":
        return paper[0] if single else paper
    joints = np.atleast_2d(np.asarray(joint_angles, dtype=float))
    previous = np.atleast_1d(np.asarray(previous_action)).astype(np.int64)
    if joints.shape != (len(paper), JOINT_COUNT) or previous.shape != (len(paper),):
        raise ValueError(f"expected joint angles ({len(paper)}, {JOINT_COUNT}) and {len(paper)} previous actions, "
                         f"got {joints.shape} and {previous.shape}")
    onehot = np.zeros((len(paper), PREVIOUS_ACTIONS))
    known = (previous >= 0) & (previous < PREVIOUS_ACTIONS)
    onehot[np.flatnonzero(known), previous[known]] = 1.0
    out = np.hstack([paper, joints, np.abs(joints), onehot])
    if feature_set in TIER_AWARE:
        left = None if remaining is None else np.broadcast_to(np.asarray(remaining), (len(paper),))
        bend = np.abs(joints).sum(axis=1)
        flags = [1] + ([3] if feature_set == "extended_tier3" else [])   # tier_last; tier_root (3 or more left)
        for k in flags:
            on = np.zeros(len(paper)) if left is None else (left == 1 if k == 1 else left >= k).astype(float)
            out = np.hstack([out, on[:, None], (on * bend)[:, None]])
    if feature_set in TERRAIN_AWARE:
        ahead = None if terrain_ahead is None else np.atleast_2d(np.asarray(terrain_ahead, dtype=float))
        if ahead is None or ahead.shape != (len(paper), TERRAIN_AHEAD_COUNT) or not np.all(np.isfinite(ahead)):
            raise FeatureSetError(f"feature set {feature_set!r} needs the terrain ahead of every row "
                                  f"({len(paper)}, {TERRAIN_AHEAD_COUNT}): data collected before the terrain_ahead "
                                  f"column was recorded cannot give it (collect it again)")
        out = np.hstack([out, ahead])
    return out[0] if single else out


def canonical_quat(q: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) x, y, z, w with w >= 0 (for w == 0, the first non-zero of x, y, z > 0)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    sign = np.sign(q[..., 3])
    # w == 0: decide on x, then y, then z, so that the choice is still unique
    for k in range(3):
        sign = np.where(sign == 0, np.sign(q[..., k]), sign)
    sign = np.where(sign == 0, 1.0, sign)
    return q * sign[..., None]


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """The conjugate (the inverse of a unit quaternion) of an (x, y, z, w) quaternion."""
    return np.asarray(q, dtype=float) * np.array([-1.0, -1.0, -1.0, 1.0])


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of quaternions (..., 4) in x, y, z, w order."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """The rotation matrix (3, 3) of one unit quaternion x, y, z, w."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def features_from_poses(positions: np.ndarray, quats: np.ndarray, terrain: Any, robot: Any) -> np.ndarray:
    """The 94 features (float64) from body positions (10, 3), quaternions (10, 4) x, y, z, w, a terrain
    with height(x, y) and a robot with body_half_width."""
    positions = np.asarray(positions, dtype=float)
    quats = np.asarray(quats, dtype=float)
    if positions.shape != (BODY_COUNT, 3) or quats.shape != (BODY_COUNT, 4):
        raise ValueError(f"expected positions (10, 3) and quaternions (10, 4), got {positions.shape} and {quats.shape}")
    if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(quats))):
        raise ValueError("body poses are not finite")
    tail_q = canonical_quat(quats[-1])
    rot = quat_to_matrix(tail_q)
    rel_pos = (positions - positions[-1]) @ rot          # rows: R^T (p_i - p_tail)
    rel_q = canonical_quat(quat_multiply(quat_conjugate(tail_q)[None, :], quats))
    radius = float(robot.body_half_width)
    x, y, z = positions.T
    clearance = z - terrain.height(x, y) - radius
    ahead = z - terrain.height(x, y + 2.0 * radius) - radius
    out = np.concatenate([np.hstack([rel_pos, rel_q]).ravel(), tail_q, clearance, ahead])
    out[np.abs(out) < 1e-15] = 0.0   # no -0.0 / round-off dust: equal states give byte-equal rows
    return out


def terrain_ahead_from_poses(positions: np.ndarray, terrain: Any, robot: Any) -> np.ndarray:
    """The terrain_ahead columns (20,) from body positions (10, 3): per body (head first), the highest ground
    of each TERRAIN_BANDS band ahead of its centre in +y, minus the body's underside z - radius (m)."""
    positions = np.asarray(positions, dtype=float)
    if positions.shape != (BODY_COUNT, 3) or not np.all(np.isfinite(positions)):
        raise ValueError(f"expected finite body positions (10, 3), got shape {positions.shape}")
    x, y, z = positions.T
    underside = z - float(robot.body_half_width)
    out = np.empty((BODY_COUNT, len(TERRAIN_BANDS)))
    for k, (near, far) in enumerate(TERRAIN_BANDS.values()):
        offsets = np.arange(near, far + TERRAIN_STEP / 2, TERRAIN_STEP)
        heights = terrain.height(x[:, None], y[:, None] + offsets[None, :])   # (10, samples)
        out[:, k] = heights.max(axis=1) - underside
    out = out.ravel()
    out[np.abs(out) < 1e-15] = 0.0
    return out


def terrain_ahead(world: Any) -> np.ndarray:
    """The terrain_ahead columns (20,) of a World's current state."""
    return terrain_ahead_from_poses(world.body_positions(), world.spec.terrain, world.spec.robot)


def state_features(world: Any) -> np.ndarray:
    """The 94 features of a World's current state (float64, shape (94,))."""
    positions, quats = world.body_poses()
    return features_from_poses(positions, quats, world.spec.terrain, world.spec.robot)


def world_features(world: Any, previous_action: int | None, feature_set: str,
                   remaining: int | None = None) -> np.ndarray:
    """The features of a feature set at a World's current state, reached by `previous_action` (None: start),
    for an action with `remaining` actions left in its tier (counting itself; TIER_AWARE sets only)."""
    paper = state_features(world)
    if feature_set == "paper":
        feature_names(feature_set)
        return paper
    previous = -1 if previous_action is None else int(previous_action)
    ahead = terrain_ahead(world) if feature_set in TERRAIN_AWARE else None
    return feature_matrix(paper, world.joint_angles(), np.array([previous]), feature_set, remaining, ahead)
