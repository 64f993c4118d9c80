"""An ensemble of linear action models that is itself one linear action model.

Every model here scores an action a at a state f as w_a . (phi(f) - mean_a) / scale_a + b_a, an affine function
of the features, so a weighted sum of several models' scores is again one: score = sum_k s_k score_k / spread_k,
folded into one set of 35 weight vectors in the same file format (plain arrays, the planner cannot tell). Only the
order of a node's actions matters to a beam, so each model's scores are first put in one unit: divided by their
spread, the mean over a data set's nodes of the standard deviation of the model's scores over the actions at the
node's state. Without that, a pairwise ranking SVM's scores (margins of about 1 between pairs) would drown a
listwise fit's (log-probabilities at a temperature) whatever the shares.

The models must share the feature set, the basis (none) and the actions, and be of one kind; their
normalisations may differ (the sum is formed in the folded form and unfolded onto the first model's).
"""
from __future__ import annotations

import json
from collections.abc import Sequence

import numpy as np

from snake_planner_node.core.dataset import Dataset
from snake_planner_node.core.models import ActionModels, ModelError


def score_spread(models: ActionModels, data: Dataset) -> float:
    """The mean over the data's nodes of the standard deviation of the model's scores of all its actions at the
    node's state (one state per node: the actions tried from it share it)."""
    groups = data.node_groups()
    if not groups:
        raise ModelError("no nodes in the data to measure the models' score spread on")
    states = data.feature_matrix(models.feature_set)[[int(rows[0]) for rows in groups]]
    return float(np.mean(np.std(models.scores(states), axis=1)))


def check_compatible(models: Sequence[ActionModels]) -> None:
    """ModelError unless the models can be summed: one kind, one feature set, no basis, the same actions."""
    first = models[0]
    for m in models[1:]:
        if m.kind != first.kind:
            raise ModelError(f"the models are of different kinds ({first.kind!r}, {m.kind!r}): their scores do not mix")
        if m.feature_set != first.feature_set:
            raise ModelError(f"the models use different feature sets ({first.feature_set!r}, {m.feature_set!r})")
        if m.basis is not None or first.basis is not None:
            raise ModelError("a model with a basis cannot be blended (its scores are not linear in the features)")
        if sorted(m.action_ids.tolist()) != sorted(first.action_ids.tolist()):
            raise ModelError("the models score different actions")


def blend(models: Sequence[ActionModels], shares: Sequence[float], spreads: Sequence[float],
          provenance: dict | None = None) -> ActionModels:
    """One model scoring sum_k shares[k] * score_k / spreads[k]; the inputs' provenance records are kept (their
    data's field seeds stay refused as held-out fields), then one record of the blend itself."""
    if len(models) < 2:
        raise ModelError("a blend needs at least two models")
    if not (len(models) == len(shares) == len(spreads)):
        raise ModelError(f"{len(models)} models, {len(shares)} shares and {len(spreads)} spreads: one of each per model")
    if any(not np.isfinite(s) or s < 0 for s in shares) or not sum(shares) > 0:
        raise ModelError(f"shares must be non-negative with a positive sum, got {list(shares)}")
    if any(not np.isfinite(s) or s <= 0 for s in spreads):
        raise ModelError(f"spreads must be positive, got {list(spreads)}")
    check_compatible(models)
    first = models[0]
    rows = {int(a): i for i, a in enumerate(first.action_ids)}
    total = float(sum(shares))
    w_folded = np.zeros_like(first.weights)
    b_folded = np.zeros_like(first.bias)
    for m, share, spread in zip(models, shares, spreads):
        order = np.array([rows[int(a)] for a in m.action_ids])
        w = m.weights / m.scale
        w_folded[order] += (share / total / spread) * w
        b_folded[order] += (share / total / spread) * (m.bias - np.sum(w * m.mean, axis=1))
    # unfold onto the first model's normalisation: w' / scale = W, b' - W . mean = B
    weights = w_folded * first.scale
    bias = b_folded + np.sum(w_folded * first.mean, axis=1)
    record = {"step": "blend", "shares": [float(s) / total for s in shares], "spreads": [float(s) for s in spreads],
              **(provenance or {})}
    return ActionModels(kind=first.kind, weights=weights, bias=bias, mean=first.mean, scale=first.scale,
                        action_ids=first.action_ids, normalised=first.normalised,
                        provenance=[p for m in models for p in m.provenance] + [json.dumps(record, sort_keys=True)],
                        feature_set=first.feature_set)
