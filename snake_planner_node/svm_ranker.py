"""The SVM ranker: orders candidate actions by their per-action SVM scores at the node's features.

It follows the search's Ranker protocol, `rank(world, previous_action, candidates) -> list[int]` (best
first, ties by id), and holds only numpy arrays, so it pickles cheaply to worker processes.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .features import state_features
from .models import ActionModels


class SvmRanker:
    """Ranks actions by w_a . (f - mean_a) / scale_a + b_a (higher is better); unknown actions last."""

    name = "svm"

    def __init__(self, models: ActionModels):
        self.kind = models.kind
        # the folded linear form: score = W f + b, one row per action id (plain arrays only)
        size = int(models.action_ids.max()) + 1
        self.known = np.zeros(size, dtype=bool)
        self.known[models.action_ids] = True
        self.W = np.zeros((size, models.weights.shape[1]))
        self.b = np.full(size, -np.inf)
        self.W[models.action_ids] = models.weights / models.scale
        self.b[models.action_ids] = models.bias - np.sum(self.W[models.action_ids] * models.mean, axis=1)

    @classmethod
    def from_file(cls, path: str | Path) -> "SvmRanker":
        """The ranker of a model file (models.ModelError when the file is bad)."""
        return cls(ActionModels.load(path))

    def scores(self, features: np.ndarray) -> np.ndarray:
        """Scores of every action id 0..max for one feature vector; -inf for ids the model lacks."""
        out = self.W @ np.asarray(features, dtype=float) + self.b
        out[~self.known] = -np.inf
        return out

    def order(self, features: np.ndarray, candidates: Sequence[int]) -> list[int]:
        """Candidates best first by score, ties (and unknown actions) by id."""
        s = self.scores(features)
        keyed = [(-(s[c] if 0 <= c < len(s) else -np.inf), c) for c in (int(c) for c in candidates)]
        return [c for _, c in sorted(keyed)]

    def rank(self, world: Any, previous_action: int | None, candidates: Sequence[int]) -> list[int]:
        """Ranker protocol: the candidates ordered best first from the world's state features."""
        return self.order(state_features(world), candidates)

    def __repr__(self) -> str:
        return f"SvmRanker(kind={self.kind!r}, actions={int(self.known.sum())})"
