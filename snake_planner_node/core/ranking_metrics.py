"""How well a model classifies and ranks on a data set: TPR / FPR rates, the truth labels, Table I
(models trained on subsets, tested on held-out data), the rank analysis of Fig. 4 and the action prior
it is compared with."""
from __future__ import annotations

import itertools
import time
from typing import Any

import numpy as np

from snake_planner_node.core.dataset import Dataset
from snake_planner_node.core.models import ActionModels
from snake_planner_node.core.training import TrainSettings, fit_dataset, labels
from snake_planner_node.core.svm_ranker import SvmRanker

TOP = 5   # the beam's width: "in the top 5" of issue 30's goal


def rates(predicted: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """True and false positive rates (and the counts behind them)."""
    predicted, truth = np.asarray(predicted, bool), np.asarray(truth, bool)
    tp, fn = int(np.sum(predicted & truth)), int(np.sum(~predicted & truth))
    fp, tn = int(np.sum(predicted & ~truth)), int(np.sum(~predicted & ~truth))
    return {"tpr": tp / max(tp + fn, 1), "fpr": fp / max(fp + tn, 1), "tp": tp, "fn": fn, "fp": fp, "tn": tn,
            "accuracy": (tp + tn) / max(tp + tn + fp + fn, 1)}


def truth_of(data: Dataset, margin: float = 0.0) -> np.ndarray:
    """The classification truth of each row (labels(): improved by more than `margin`, not pruned)."""
    return labels(data.improvement(), data.columns["pruned"], margin)


def classify_rates(models: ActionModels, data: Dataset, margin: float = 0.0) -> dict[str, float]:
    """The classifier's rates (rates()) on the rows of `data` against truth_of(data)."""
    predicted = models.decision_function(data.feature_matrix(models.feature_set), data.columns["action"]) > 0
    return rates(predicted, truth_of(data, margin))


def rank_analysis(models: ActionModels, data: Dataset, prior: np.ndarray | None = None,
                  target: str = "one_step") -> dict[str, Any]:
    """At each node with all actions evaluated and one unpruned: the model's rank (1 = first) of the truly
    best unpruned action (highest target: reward after for one_step, best reward in its subtree for
    tier_value; ties: lower id), and the same for an action-prior ranker."""
    value = data.target(target)
    ranker = SvmRanker(models)
    X = data.feature_matrix(models.feature_set)
    ids = sorted(int(a) for a in models.action_ids)
    ranks, prior_ranks = [], []
    skipped = 0
    for rows in data.node_groups():
        acts = data.columns["action"][rows]
        if sorted(acts.tolist()) != ids:
            skipped += 1
            continue
        alive = ~data.columns["pruned"][rows]
        if not alive.any():
            skipped += 1
            continue
        reward = np.where(alive, value[rows], -np.inf)
        best = int(min(zip(-reward, acts))[1])
        order = ranker.order(X[rows[0]], ids)
        ranks.append(order.index(best) + 1)
        if prior is not None:
            prior_order = sorted(ids, key=lambda a: (-prior[a], a))
            prior_ranks.append(prior_order.index(best) + 1)
    ranks_a = np.array(ranks)

    def shares(r: np.ndarray) -> dict[str, float]:
        return {f"top_{k}": float(np.mean(r <= k)) if len(r) else 0.0 for k in (1, 5, 10)}

    out: dict[str, Any] = {"nodes": len(ranks), "skipped_nodes": skipped, **shares(ranks_a),
                           "median_rank": float(np.median(ranks_a)) if len(ranks_a) else None,
                           "histogram": np.bincount(ranks_a, minlength=len(ids) + 1)[1:].tolist(),
                           "random_ranker": {f"top_{k}": k / len(ids) for k in (1, 5, 10)}}
    if prior is not None:
        out["prior_ranker"] = shares(np.array(prior_ranks))
    return out


def best_unpruned(value: np.ndarray, alive: np.ndarray) -> int:
    """Index of the best unpruned value (ties: the first), as rank_analysis counts a node's best action."""
    return int(np.argmax(np.where(alive, value, -np.inf)))


def top_set(score: np.ndarray, k: int = TOP) -> set[int]:
    """Indices of the k highest scores (ties: the first)."""
    return set(np.argsort(-score, kind="stable")[:k].tolist())


def label_agreement(draws: list[tuple[np.ndarray, np.ndarray]], model_scores: dict[str, np.ndarray]) -> dict[str, Any]:
    """How far several draws of one state's labels agree (each draw: the actions' values and which are unpruned,
    in one order of actions; bench/label_noise.py): over ordered pairs of draws, the same best action, one's best
    in the other's top TOP, the value (mm) one's best loses in the other; the best of each draw in the top TOP by
    mean rank over the other draws ("pooled"); each model's share of draws whose best is in its top TOP."""
    bests = [best_unpruned(v, a) for v, a in draws]
    pairs = list(itertools.permutations(range(len(draws)), 2))
    ranks = np.array([np.argsort(np.argsort(-v, kind="stable")) for v, _ in draws])   # 0 = a draw's best
    out: dict[str, Any] = {
        "best_same": float(np.mean([bests[i] == bests[j] for i, j in pairs])),
        "best_in_other_top5": float(np.mean([bests[j] in top_set(draws[i][0]) for i, j in pairs])),
        # the 5 with the best mean rank over the other draws: a ranker of the state's label distribution
        "best_in_pooled_top5": float(np.mean([bests[j] in top_set(-ranks[[i for i in range(len(draws)) if i != j]].mean(0))
                                              for j in range(len(draws))])),
        "loss_mm": float(np.mean([(draws[j][0][bests[j]] - draws[j][0][bests[i]]) * 1000 for i, j in pairs])),
        "median_gap_mm": float(np.mean([(v[b] - np.median(v)) * 1000 for (v, _), b in zip(draws, bests)])),
        "bests": bests,
    }
    for name, score in model_scores.items():
        out[f"model:{name}"] = float(np.mean([b in top_set(score) for b in bests]))
    return out


def action_prior(data: Dataset, n: int, margin: float = 0.0) -> np.ndarray:
    """Share of improving rows per action in the training data: a state-blind ranker to compare with."""
    truth = truth_of(data, margin)
    counts = np.bincount(data.columns["action"], minlength=n).astype(float)
    hits = np.bincount(data.columns["action"], weights=truth.astype(float), minlength=n)
    return hits / np.maximum(counts, 1)


def table_1(training: Dataset, held: Dataset, train_settings: TrainSettings, C: float) -> dict[str, dict[str, Any]]:
    """Table I as the paper defines it (the one-step improvement, the paper's 94 features): held-out TPR / FPR
    of three classifier variants trained on `training`."""
    margin = train_settings.improvement_margin
    variants = {"1000 / not normalised": dict(samples_per_action=1000, normalise=False),
                "1000 / normalised": dict(samples_per_action=1000, normalise=True),
                "full / normalised": dict(samples_per_action=0, normalise=True)}
    table = {}
    for name, change in variants.items():
        s = TrainSettings.from_dict({**train_settings.to_dict(), "kind": "classify", "target": "one_step",
                                     "features": "paper", "C": C, **change})
        t0 = time.monotonic()
        m = fit_dataset(training, s)
        fit_time = time.monotonic() - t0
        table[name] = {**classify_rates(m, held, margin), "train": classify_rates(m, training, margin),
                       "fit_time_s": round(fit_time, 3), "settings": s.to_dict()}
    return table
