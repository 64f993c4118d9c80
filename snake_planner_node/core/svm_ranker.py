"""The SVM ranker: orders candidate actions by their per-action SVM scores at the node's features.

It follows the search's Ranker protocol, `rank(world, previous_action, candidates) -> list[int]` (best
first, ties by id), and holds only numpy arrays, so it pickles cheaply to worker processes.

One rule is not learned: in `rank`, an action whose expansion from the current joint angles moves no
joint by more than NO_OP_TOLERANCE (relax or a follow-the-leader shift of a straight snake) goes behind
every other candidate. A linear model of the signed features cannot see that "relax" does nothing to a
straight snake (it is usually good, and bend magnitude is not linear in the features); without this rule
the beam search at the straight start state expands five no-ops, the state never changes, and a d = 60
plan is 60 relaxes (measured on held-out field 9050 with models/default.npz; docs/results.md).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from snake_sim_node.core.expansion import expand

from snake_planner_node.core.basis import fourier_features
from snake_planner_node.core.features import world_features
from snake_planner_node.core.models import ActionModels

NO_OP_TOLERANCE = 5e-3   # rad: an expansion that moves no joint target further than this is a no-op
# (a settled box snake rests with joint angles up to 7e-4 rad off zero: a shift of that is not a motion)


class SvmRanker:
    """Ranks actions by w_a . (phi(f) - mean_a) / scale_a + b_a (higher is better; phi: the model's basis, or
    the identity); unknown actions last."""

    name = "svm"

    def __init__(self, models: ActionModels):
        self.kind = models.kind
        self.feature_set = models.feature_set
        # phi, what the linear models see of the features: the basis's arrays (none: the features themselves)
        self.basis = () if models.basis is None else models.basis.arrays()
        # the folded linear form: score = W f + b, one row per action id (plain arrays only)
        size = int(models.action_ids.max()) + 1
        self.known = np.zeros(size, dtype=bool)
        self.known[models.action_ids] = True
        self.W = np.zeros((size, models.weights.shape[1]))
        self.b = np.full(size, -np.inf)
        self.W[models.action_ids] = models.weights / models.scale
        self.b[models.action_ids] = models.bias - np.sum(self.W[models.action_ids] * models.mean, axis=1)

    @classmethod
    def from_file(cls, path: str | Path, expect_features: str | None = None) -> "SvmRanker":
        """The ranker of a model file (models.ModelError when the file is bad, or of another feature set
        than `expect_features` asks for)."""
        return cls(ActionModels.load(path, expect_features))

    def scores(self, features: np.ndarray) -> np.ndarray:
        """Scores of every action id 0..max for one feature vector; -inf for ids the model lacks."""
        f = np.asarray(features, dtype=float)
        out = self.W @ (fourier_features(f, *self.basis) if self.basis else f) + self.b
        out[~self.known] = -np.inf
        return out

    def order(self, features: np.ndarray, candidates: Sequence[int]) -> list[int]:
        """Candidates best first by score, ties (and unknown actions) by id."""
        s = self.scores(features)
        keyed = [(-(s[c] if 0 <= c < len(s) else -np.inf), c) for c in (int(c) for c in candidates)]
        return [c for _, c in sorted(keyed)]

    def rank(self, world: Any, previous_action: int | None, candidates: Sequence[int],
             remaining: int | None = None) -> list[int]:
        """Ranker protocol: the candidates best first by score at the world's features, no-ops last."""
        order = self.order(world_features(world, previous_action, self.feature_set, remaining), candidates)
        noop = no_op_actions(world, order)
        return [c for c in order if c not in noop] + [c for c in order if c in noop]

    def __repr__(self) -> str:
        return f"SvmRanker(kind={self.kind!r}, actions={int(self.known.sum())})"


def no_op_actions(world: Any, candidates: Sequence[int]) -> set[int]:
    """The candidates whose expansion from the world's joint angles moves no joint target (pure, no
    simulation). Every candidate is expanded in full, the same expansion the simulator runs, so the rule
    has no second model of the actions; expand() is vectorised over the ticks of an action (issue 13: this
    test was 16 % of a beam search; docs/performance.md)."""
    spec = world.spec
    angles = world.joint_angles()
    actions, robot, rate = spec.actions, spec.robot, spec.physics.control_rate
    out = set()
    for c in candidates:
        targets = expand(angles, actions.get(int(c)), robot, actions, rate)
        if float(np.max(np.abs(targets - angles))) < NO_OP_TOLERANCE:
            out.add(int(c))
    return out
