"""Fitting the per-action models of snake_planner_node.core.models (paper section IV-D) with scikit-learn.

The targets and their scalings are described in models.py; this module turns a dataset into an ActionModels.
It is kept apart from models.py so that what scores a model (a ranker, in every search worker) never loads
scikit-learn or scipy (about 1 s and tens of MB per process)."""
from __future__ import annotations

import json
import warnings
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from scipy import sparse
from scipy.optimize import minimize
from scipy.stats import rankdata
from sklearn.exceptions import ConvergenceWarning
from sklearn.kernel_approximation import RBFSampler
from sklearn.svm import LinearSVC, LinearSVR

from snake_planner_node.core.basis import BasisError, FourierBasis
from snake_planner_node.core.features import FEATURE_SETS, TIER_AWARE, feature_names
from snake_planner_node.core.models import KINDS, RANK_LOSSES, TARGET_SCALINGS, TARGETS, ActionModels


@dataclass(frozen=True)
class TrainSettings:
    """How the per-action SVMs are fit (config/learning.yaml `train`)."""

    kind: str = "classify"
    samples_per_action: int = 1000     # 0: every row
    normalise: bool = True
    C: float = 1.0
    fp_penalty: float = 1.0
    fn_penalty: float = 1.0
    improvement_margin: float = 0.0
    max_iter: int = 20000
    seed: int = 0
    target: str = "one_step"
    features: str = "paper"
    target_scaling: str = "global"
    basis_components: int = 0          # random Fourier features under the linear SVMs (0: none; basis.py)
    basis_gamma: float = 0.002         # their RBF kernel's gamma, on standardised features
    rank_top: int = 5                  # kind rank: the node's best `rank_top` actions are paired with the rest
    pairs_per_node: int = 60           # kind rank: pairs sampled per node (0: every such pair)
    rank_loss: str = "pairwise"        # kind rank: "pairwise" (a ranking SVM) or "listwise" (ListNet, per node)
    temperature: float = 0.05          # kind rank, listwise: of the node's target distribution (smaller: sharper)

    def __post_init__(self) -> None:
        """The invariants every TrainSettings keeps (ValueError names the value that breaks one)."""
        for name, choices in (("kind", KINDS), ("target", TARGETS), ("target_scaling", TARGET_SCALINGS),
                              ("features", tuple(FEATURE_SETS))):
            value = getattr(self, name)
            if value not in choices:
                raise ValueError(f"{name} must be one of {', '.join(choices)}, got {value!r}")
        if self.samples_per_action < 0:
            raise ValueError(f"samples_per_action must be >= 0, got {self.samples_per_action}")
        for name in ("C", "fp_penalty", "fn_penalty"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if self.basis_components < 0:
            raise ValueError(f"basis_components must be >= 0, got {self.basis_components}")
        if not (np.isfinite(self.basis_gamma) and self.basis_gamma > 0):
            raise ValueError(f"basis_gamma must be a positive number, got {self.basis_gamma!r}")
        if self.rank_top < 1 or self.pairs_per_node < 0:
            raise ValueError(f"rank_top must be >= 1 and pairs_per_node >= 0, got {self.rank_top}, {self.pairs_per_node}")
        if self.rank_loss not in RANK_LOSSES:
            raise ValueError(f"rank_loss must be one of {', '.join(RANK_LOSSES)}, got {self.rank_loss!r}")
        if not (np.isfinite(self.temperature) and self.temperature > 0):
            raise ValueError(f"temperature must be a positive number, got {self.temperature!r}")
        if self.max_iter <= 0:
            raise ValueError(f"max_iter must be positive, got {self.max_iter}")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "TrainSettings":
        """Settings from a mapping (config/learning.yaml `train`); unknown keys are refused."""
        known = {k: data[k] for k in cls.__dataclass_fields__ if k in data}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ValueError(f"unknown train settings: {', '.join(unknown)}")
        types = {"kind": str, "samples_per_action": int, "normalise": bool, "C": float, "fp_penalty": float,
                 "fn_penalty": float, "improvement_margin": float, "max_iter": int, "seed": int, "target": str,
                 "features": str, "target_scaling": str, "basis_components": int, "basis_gamma": float,
                 "rank_top": int, "pairs_per_node": int, "rank_loss": str, "temperature": float}
        return cls(**{k: types[k](v) for k, v in known.items()})

    def to_dict(self) -> dict[str, Any]:
        """The settings as a plain dict (what provenance records)."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}



def labels(improvement: np.ndarray, pruned: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Classification target: the action improved the reward by more than `margin` and was not pruned."""
    return (np.asarray(improvement) > margin) & ~np.asarray(pruned, dtype=bool)


def sample_rows(actions: np.ndarray, action: int, limit: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of up to `limit` rows of `action` (all when limit is 0), sorted."""
    rows = np.flatnonzero(actions == action)
    if limit and len(rows) > limit:
        rows = np.sort(rng.choice(rows, size=limit, replace=False))
    return rows


def fit_fourier_basis(X: np.ndarray, components: int, gamma: float, seed: int) -> FourierBasis:
    """The basis of `components` cosines for the rows X (N, F): standardised over X, the frequencies drawn by
    scikit-learn's RBFSampler with `gamma` and `seed`."""
    X = np.asarray(X, dtype=float)
    if components <= 0 or not (np.isfinite(gamma) and gamma > 0):
        raise BasisError(f"components must be positive and gamma a positive number, got {components}, {gamma}")
    center = X.mean(axis=0)
    spread = X.std(axis=0)
    spread = np.where(spread > 1e-12, spread, 1.0)   # constant features (e.g. the tail's own pose)
    sampler = RBFSampler(gamma=gamma, n_components=int(components), random_state=int(seed))
    sampler.fit((X - center) / spread)
    return FourierBasis(center=center, spread=spread, weights=sampler.random_weights_, offset=sampler.random_offset_)


def _inputs(X: np.ndarray, actions: np.ndarray, target: np.ndarray, settings: TrainSettings,
            action_ids: Sequence[int] | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int], FourierBasis | None]:
    """The fit's checked inputs: (X through the settings' basis, actions, target, the sorted action ids, the
    basis or None); ValueError when the shapes do not fit the feature set."""
    X = np.asarray(X, dtype=float)
    actions = np.asarray(actions)
    target = np.asarray(target)
    width = len(feature_names(settings.features))
    if X.ndim != 2 or X.shape[1] != width or len(actions) != len(X) or len(target) != len(X):
        raise ValueError(f"X must be (N, {width}) with N actions and targets; got {X.shape}, {actions.shape}, {target.shape}")
    ids = sorted(int(a) for a in (np.unique(actions) if action_ids is None else action_ids))
    basis = None
    if settings.basis_components:
        basis = fit_fourier_basis(X, settings.basis_components, settings.basis_gamma, settings.seed)
        X = basis.transform(X)
    return X, actions, target, ids, basis


def fit(X: np.ndarray, actions: np.ndarray, target: np.ndarray, settings: TrainSettings,
        action_ids: Sequence[int] | None = None, provenance: Sequence[dict[str, Any]] = ()) -> ActionModels:
    """Fit one scaler + linear SVM per action. `target`: booleans (classify) or reward changes (regress)."""
    X, actions, target, ids, basis = _inputs(X, actions, target, settings, action_ids)
    width = X.shape[1]
    rng = np.random.Generator(np.random.PCG64(settings.seed))
    A = len(ids)
    weights, bias = np.zeros((A, width)), np.zeros(A)
    mean, scale = np.zeros((A, width)), np.ones((A, width))
    report: dict[str, Any] = {"rows": {}, "positives": {}, "converged": {}}
    # regression targets are tiny (metres); fit them in units of their spread so C means the same thing
    target_scale = 1.0
    if settings.kind == "regress":
        spread = float(np.std(target.astype(float)))
        target_scale = spread if spread > 0 else 1.0
    for i, a in enumerate(ids):
        rows = sample_rows(actions, a, settings.samples_per_action, rng)
        report["rows"][a] = int(len(rows))
        if len(rows) == 0:
            bias[i] = -1.0 if settings.kind == "classify" else 0.0   # never seen: never recommended
            continue
        Xa = X[rows]
        if settings.normalise:
            mean[i] = Xa.mean(axis=0)
            std = Xa.std(axis=0)
            scale[i] = np.where(std > 1e-12, std, 1.0)   # constant features (e.g. the tail's own pose)
        Z = (Xa - mean[i]) / scale[i]
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ConvergenceWarning)
            if settings.kind == "classify":
                y = target[rows].astype(bool)
                report["positives"][a] = int(y.sum())
                if y.all() or not y.any():
                    bias[i] = 1.0 if y.all() else -1.0    # one class only: a constant answer
                    report["converged"][a] = True
                    continue
                svm = LinearSVC(C=settings.C, class_weight={False: settings.fp_penalty, True: settings.fn_penalty},
                                dual="auto", max_iter=settings.max_iter, random_state=settings.seed)
                svm.fit(Z, y)
                weights[i], bias[i] = svm.coef_[0], svm.intercept_[0]
            else:
                y = target[rows].astype(float) / target_scale
                svm = LinearSVR(C=settings.C, epsilon=0.0, loss="squared_epsilon_insensitive", dual="auto",
                                max_iter=settings.max_iter, random_state=settings.seed)
                svm.fit(Z, y)
                weights[i], bias[i] = svm.coef_ * target_scale, float(np.ravel(svm.intercept_)[0]) * target_scale
        report["converged"][a] = not any(issubclass(w.category, ConvergenceWarning) for w in caught)
    record = {"step": "train", "settings": settings.to_dict(), "rows_total": int(len(X)),
              "target_scale": target_scale, **report}
    provenance = [json.dumps(p, sort_keys=True) for p in provenance] + [json.dumps(record, sort_keys=True)]
    return ActionModels(kind=settings.kind, weights=weights, bias=bias, mean=mean, scale=scale,
                        action_ids=np.array(ids), normalised=settings.normalise, provenance=provenance,
                        feature_set=settings.features, basis=basis)


def fit_prior(dataset: Any, settings: TrainSettings, action_ids: Sequence[int] | None = None) -> ActionModels:
    """The state-blind baseline: each action's score its mean target over the training rows (the same target,
    scaling and pruned-row rule as fit_dataset). With a tier-aware feature set it keeps two means per action,
    for a tier's last action and for the others (weight on tier_last), and is still blind to the state."""
    c = dataset.columns
    target = _regression_target(dataset, settings)
    ids = sorted(int(a) for a in (np.unique(c["action"]) if action_ids is None else action_ids))
    names = feature_names(settings.features)
    weights = np.zeros((len(ids), len(names)))
    last = (c["remaining"] == 1) if settings.features in TIER_AWARE else np.zeros(len(target), dtype=bool)

    def mean(mask: np.ndarray) -> float:
        return float(target[mask].mean()) if mask.any() else -np.inf

    bias = np.array([mean((c["action"] == a) & ~last) for a in ids])
    floor = float(np.min(bias[np.isfinite(bias)])) - 1.0 if np.isfinite(bias).any() else 0.0
    bias[~np.isfinite(bias)] = floor
    if settings.features in TIER_AWARE:
        at_last = np.array([mean((c["action"] == a) & last) for a in ids])
        at_last[~np.isfinite(at_last)] = floor
        weights[:, names.index("tier_last")] = at_last - bias
    record = {"step": "prior", "settings": settings.to_dict(), "rows_total": int(len(target))}
    return ActionModels(kind="regress", weights=weights, bias=bias, mean=np.zeros((len(ids), len(names))),
                        scale=np.ones((len(ids), len(names))), action_ids=np.array(ids), normalised=False,
                        provenance=[json.dumps(record, sort_keys=True)], feature_set=settings.features)


def fitted_target(dataset: Any, name: str) -> np.ndarray:
    """Each row's target `name` as the fits see it: a pruned row's clipped to <= 0 (it is never expanded:
    worth nothing more than the worst)."""
    value = dataset.target(name)
    return np.where(dataset.columns["pruned"], np.minimum(value, 0.0), value)


def _regression_target(dataset: Any, settings: TrainSettings) -> np.ndarray:
    """The regression target of fit_dataset: fitted_target, scaled as target_scaling says."""
    target = fitted_target(dataset, settings.target)
    return node_relative(target, dataset.node_groups() if settings.target_scaling != "global" else [],
                         settings.target_scaling)


def node_relative(target: np.ndarray, groups: Sequence[np.ndarray], scaling: str) -> np.ndarray:
    """The target of each row relative to the other actions tried from the same state (TARGET_SCALINGS).

    Why: a beam only compares actions at one node, and most of a raw reward change's variance is the node's
    own (a snake far across has rewards ten times larger than one at the start); per-action linear models
    spend their capacity on that shared offset unless it is taken out. A node whose actions are all equal
    gets 0 everywhere (nothing to learn about the order there)."""
    target = np.asarray(target, dtype=float)
    if scaling == "global":
        return target.copy()
    if scaling not in TARGET_SCALINGS:
        raise ValueError(f"target_scaling must be one of {', '.join(TARGET_SCALINGS)}, got {scaling!r}")
    out = np.zeros_like(target)
    for rows in groups:
        values = target[rows]
        if len(rows) < 2 or np.ptp(values) <= 1e-12 * max(1.0, float(np.max(np.abs(values)))):
            continue
        if scaling == "node_z":
            out[rows] = (values - values.mean()) / values.std()
        else:
            out[rows] = (rankdata(values) - 1) / (len(rows) - 1) - 0.5
    return out


def ranking_pairs(target: np.ndarray, groups: Sequence[np.ndarray], top: int, per_node: int,
                  rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(better, worse) row indices of the pairs a beam's decision rests on: in each node, each of its `top` best
    rows by `target` with each row outside them that is worse (ties give no pair), at most `per_node` of them
    drawn at random per node (0: all)."""
    better, worse = [], []
    for rows in groups:
        rows = np.asarray(rows)
        if len(rows) < 2:
            continue
        order = rows[np.argsort(-target[rows], kind="stable")]
        lead, rest = order[:top], order[top:]
        if len(rest) == 0:   # a node with at most `top` rows: every strictly ordered pair
            lead, rest = order[:-1], order[1:]
        b, w = np.meshgrid(lead, rest, indexing="ij")
        b, w = b.ravel(), w.ravel()
        keep = target[b] > target[w] + 1e-12
        b, w = b[keep], w[keep]
        if per_node and len(b) > per_node:
            pick = rng.choice(len(b), size=per_node, replace=False)
            b, w = b[pick], w[pick]
        better.append(b)
        worse.append(w)
    if not better:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    return np.concatenate(better).astype(int), np.concatenate(worse).astype(int)


def listwise_targets(target: np.ndarray, groups: Sequence[np.ndarray], temperature: float) -> np.ndarray:
    """Each row's probability in its node's target distribution (ListNet's top-one probabilities): a softmax
    over the node's rows of their target standardised within the node, divided by `temperature` (a node whose
    rows all tie: uniform). The scale of a node's values (metres at one state, centimetres at another) drops
    out, as it does for the beam, which only orders them."""
    p = np.zeros(len(target))
    for rows in groups:
        t = target[rows]
        spread = t.std()
        z = (t - t.mean()) / spread if spread > 1e-12 else np.zeros(len(t))
        e = np.exp((z - z.max()) / temperature)
        p[rows] = e / e.sum()
    return p


class _NodeSoftmax:
    """The listwise objective of `fit_listwise` and its gradient, on rows ordered node by node."""

    def __init__(self, Z: np.ndarray, block: np.ndarray, p: np.ndarray, sizes: np.ndarray, A: int, C: float):
        self.A, self.F, self.C, self.p = A, Z.shape[1], C, p
        self.starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        self.node = np.repeat(np.arange(len(sizes)), sizes)
        self.rows = [np.flatnonzero(block == a) for a in range(A)]   # each action's rows, and their features
        self.Z = [Z[r] for r in self.rows]

    def scores(self, W: np.ndarray) -> np.ndarray:
        s = np.empty(len(self.p))
        for a, rows in enumerate(self.rows):
            s[rows] = self.Z[a] @ W[a]
        return s

    def softmax(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(each row's softmax within its node, each node's log-sum-exp)."""
        top = np.maximum.reduceat(s, self.starts)
        e = np.exp(s - top[self.node])
        total = np.add.reduceat(e, self.starts)
        return e / total[self.node], top + np.log(total)

    def __call__(self, theta: np.ndarray) -> tuple[float, np.ndarray]:
        """C * (the nodes' cross-entropy of the model's softmax against p) + |w|^2 / 2 (biases free)."""
        W = theta.reshape(self.A, self.F)
        s = self.scores(W)
        q, lse = self.softmax(s)
        loss = self.C * float(lse.sum() - self.p @ s) + 0.5 * float(np.sum(W[:, :-1] ** 2))
        g = self.C * (q - self.p)
        grad = np.stack([self.Z[a].T @ g[rows] for a, rows in enumerate(self.rows)])
        grad[:, :-1] += W[:, :-1]
        return loss, grad.ravel()


def fit_listwise(Z: np.ndarray, block: np.ndarray, target: np.ndarray, groups: Sequence[np.ndarray], A: int,
                 settings: TrainSettings) -> tuple[np.ndarray, dict[str, Any]]:
    """The joint scorers W (A x F, bias last) of the listwise loss (ListNet, Cao et al. 2007): at each node, the
    cross-entropy between listwise_targets and the softmax of the node's scores, with an L2 penalty (C as the
    SVM's: the loss's weight against |w|^2 / 2), by L-BFGS. Rows of unknown actions (block -1) are left out,
    and nodes with fewer than two rows. The beam keeps a node's best few of 35: this loss weighs each node's
    whole order by how far each action is from the best, where the pairs of ranking_pairs see only signs."""
    kept = [r[block[r] >= 0] for r in groups]
    kept = [r for r in kept if len(r) >= 2]
    F = Z.shape[1]
    if not kept:
        return np.zeros((A, F)), {"nodes": 0, "converged": True}
    rows = np.concatenate(kept)
    sizes = np.array([len(r) for r in kept])
    local = np.split(np.arange(len(rows)), np.cumsum(sizes)[:-1])
    p = listwise_targets(target[rows], local, settings.temperature)
    objective = _NodeSoftmax(Z[rows], block[rows], p, sizes, A, settings.C)
    result = minimize(objective, np.zeros(A * F), jac=True, method="L-BFGS-B",
                      options={"maxiter": settings.max_iter, "maxfun": 2 * settings.max_iter})
    W = result.x.reshape(A, F)
    s = objective.scores(W)
    # the share of nodes whose best row the fitted scores put in their top rank_top (on the training rows)
    hits = [int(np.argmax(target[rows][r])) in set(np.argsort(-s[r], kind="stable")[:settings.rank_top].tolist())
            for r in local]
    return W, {"nodes": len(kept), "converged": bool(result.success), "iterations": int(result.nit),
               "loss": float(result.fun), "train_top_hit": float(np.mean(hits))}


def fit_ranking(X: np.ndarray, actions: np.ndarray, target: np.ndarray, groups: Sequence[np.ndarray],
                settings: TrainSettings, action_ids: Sequence[int] | None = None,
                provenance: Sequence[dict[str, Any]] = ()) -> ActionModels:
    """The 35 per-action linear scorers fit jointly, on the order of the actions inside each node - all a beam
    uses, and nothing of the node's shared offset. rank_loss "pairwise": one pairwise ranking SVM (Herbrich et
    al.; for search guidance Garrett, Kaelbling & Lozano-Perez, IJCAI 2016): for each pair of ranking_pairs,
    action a's row better than action b's, the hinge on w_a.z_i + b_a - (w_b.z_j + b_b) >= 1. "listwise":
    fit_listwise. One scaler for all actions (so the scores are comparable); the same file format as the
    per-action models (kind "rank": higher is better)."""
    X, actions, target, ids, basis = _inputs(X, actions, target.astype(float), settings, action_ids)
    width = X.shape[1]
    rng = np.random.Generator(np.random.PCG64(settings.seed))
    mean, scale = np.zeros(width), np.ones(width)
    if settings.normalise:
        mean = X.mean(axis=0)
        std = X.std(axis=0)
        scale = np.where(std > 1e-12, std, 1.0)
    Z = np.hstack([(X - mean) / scale, np.ones((len(X), 1))])   # the last column: each action's bias
    slot = {a: i for i, a in enumerate(ids)}
    block = np.array([slot.get(int(a), -1) for a in actions])
    if settings.rank_loss == "listwise":
        W, report = fit_listwise(Z, block, target, groups, len(ids), settings)
        report = {**report, "rows": {a: int(np.count_nonzero(actions == a)) for a in ids},
                  "converged": {a: report["converged"] for a in ids}}   # one joint fit, recorded per action
        return _rank_models(W, width, mean, scale, ids, settings, basis, report, len(X), provenance)
    better, worse = ranking_pairs(target, groups, settings.rank_top, settings.pairs_per_node, rng)
    known = (block[better] >= 0) & (block[worse] >= 0)
    better, worse = better[known], worse[known]
    A, F = len(ids), width + 1
    weights, bias = np.zeros((A, width)), np.zeros(A)
    report: dict[str, Any] = {"pairs": int(len(better)), "nodes": int(len(groups)),
                              "rows": {a: int(np.count_nonzero(actions == a)) for a in ids},
                              "converged": {a: True for a in ids}}   # no pairs: nothing to fit, zero scores
    if len(better):
        # each pair's difference vector phi(z_i, a) - phi(z_j, b), sparse (2F of A*F entries); half the pairs
        # flipped so that the SVM sees two classes, fit without an intercept (a shift cancels in a pair)
        sign = np.where(rng.random(len(better)) < 0.5, 1.0, -1.0)
        n = len(better)
        cols = np.concatenate([block[better][:, None] * F + np.arange(F), block[worse][:, None] * F + np.arange(F)], axis=1)
        vals = np.concatenate([Z[better] * sign[:, None], -Z[worse] * sign[:, None]], axis=1)
        D = sparse.csr_matrix((vals.ravel(), (np.repeat(np.arange(n), 2 * F), cols.ravel())), shape=(n, A * F))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ConvergenceWarning)
            svm = LinearSVC(C=settings.C, fit_intercept=False, dual="auto", max_iter=settings.max_iter,
                            random_state=settings.seed)
            svm.fit(D, sign > 0)
        W = svm.coef_.reshape(A, F)
        weights, bias = W[:, :width].copy(), W[:, width].copy()
        converged = not any(issubclass(w.category, ConvergenceWarning) for w in caught)
        report["converged"] = {a: converged for a in ids}   # one joint fit, recorded per action as the other kinds
        report["pair_accuracy"] = float(np.mean((svm.decision_function(D) > 0) == (sign > 0)))
    return _rank_models(np.hstack([weights, bias[:, None]]), width, mean, scale, ids, settings, basis, report,
                        len(X), provenance)


def _rank_models(W: np.ndarray, width: int, mean: np.ndarray, scale: np.ndarray, ids: list[int],
                 settings: TrainSettings, basis: FourierBasis | None, report: dict[str, Any], rows: int,
                 provenance: Sequence[dict[str, Any]]) -> ActionModels:
    """The kind-"rank" model file of joint scorers W (A x width + 1, bias last), with its training record."""
    A = len(ids)
    record = {"step": "train", "settings": settings.to_dict(), "rows_total": int(rows), **report}
    provenance = [json.dumps(p, sort_keys=True) for p in provenance] + [json.dumps(record, sort_keys=True)]
    return ActionModels(kind="rank", weights=W[:, :width].copy(), bias=W[:, width].copy(), mean=np.tile(mean, (A, 1)),
                        scale=np.tile(scale, (A, 1)), action_ids=np.array(ids), normalised=settings.normalise,
                        provenance=provenance, feature_set=settings.features, basis=basis)


def fit_dataset(dataset: Any, settings: TrainSettings, action_ids: Sequence[int] | None = None,
                provenance: Sequence[dict[str, Any]] = ()) -> ActionModels:
    """Fit on a dataset.Dataset with the target the settings name."""
    c = dataset.columns
    if settings.kind == "rank":   # the order inside each node: no scaling of the target needed
        return fit_ranking(dataset.feature_matrix(settings.features), c["action"], fitted_target(dataset, settings.target),
                           dataset.node_groups(),
                           settings, action_ids, provenance)
    if settings.kind == "classify":
        target = labels(dataset.target(settings.target), c["pruned"], settings.improvement_margin)
    else:
        target = _regression_target(dataset, settings)
    return fit(dataset.feature_matrix(settings.features), c["action"], target, settings, action_ids, provenance)
