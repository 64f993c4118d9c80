"""Per-action linear SVMs (paper section IV-D): for each atomic action, a scaler (zero mean, unit variance
over that action's training rows) and a linear SVM from scikit-learn, stored as plain arrays.

kind "classify": LinearSVC on the sign of the reward improvement (reward_after - node_reward > margin),
  with separate class weights for false positives (negatives' weight) and false negatives (positives').
kind "regress": LinearSVR on the reward change reward_after - node_reward (within one node this ranks the
  actions exactly as the predicted reward after would, since the node's reward is shared).

target "one_step" (the paper's): the change after the action. target "tier_value": the best reward reached
  in the action's subtree within the rest of its tier, minus the node's reward (dataset column tier_best) -
  what a beam inside a tier needs to know. Regression scores of every action are then predictions of one
  common quantity in one unit (metres of reward), so they are comparable across the 35 separately trained
  models; raw classification margins are not.
target_scaling (regression): "global" fits the target in units of its spread over all rows; "node_z" /
  "node_rank" fit it standardised / ranked among the actions tried from the same state. A beam compares
  actions at one node only, so what each per-action model must get right is the order within a node; the
  node's shared part (a snake far across has rewards many times larger than one at the start) is noise to
  that order and is taken out. Ranks also make a few huge reward changes count no more than small ones.
features: a named feature set of snake_planner_node.core.features ("paper": the 94; "extended": 165;
  "extended_tier": 167, the extended set and whether the scored action is its tier's last).

A model file is an .npz of plain arrays (see `save`), loaded with allow_pickle=False and checked before
use: a truncated file, a pickle, wrong shapes, other features or a newer version are refused.
"""
from __future__ import annotations

import json
import os
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from snake_planner_node.core.features import FEATURE_SETS, FeatureSetError, feature_names

MODEL_SCHEMA = "snake_atomic/svm_model"
MODEL_VERSION = 2           # 2: the feature_set array (version-1 files are the "paper" set and still load)
ACTION_ID_LIMIT = 1024      # an id beyond any action set: refused before it sizes an array (ids are 0..34)
KINDS = ("classify", "regress")
TARGETS = ("one_step", "tier_value")
# How a regression target is put in one unit before the fit: "global" divides by its spread over all rows;
# "node_z" standardises it among the actions tried from the same state (subtract the node's mean, divide by
# its spread); "node_rank" replaces it by its rank among them (-0.5 worst .. +0.5 best, ties averaged).
TARGET_SCALINGS = ("global", "node_z", "node_rank")
ARRAYS = ("schema", "version", "kind", "normalised", "weights", "bias", "mean", "scale", "action_ids",
          "feature_names", "provenance")      # and "feature_set" (absent in version-1 files: "paper")


class ModelError(ValueError):
    """A model file is unreadable, malformed, from a newer version, or does not fit this code."""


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

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        if self.target not in TARGETS:
            raise ValueError(f"target must be one of {', '.join(TARGETS)}, got {self.target!r}")
        if self.target_scaling not in TARGET_SCALINGS:
            raise ValueError(f"target_scaling must be one of {', '.join(TARGET_SCALINGS)}, got {self.target_scaling!r}")
        if self.features not in FEATURE_SETS:
            raise ValueError(f"features must be one of {', '.join(FEATURE_SETS)}, got {self.features!r}")
        if self.samples_per_action < 0:
            raise ValueError(f"samples_per_action must be >= 0, got {self.samples_per_action}")
        for name in ("C", "fp_penalty", "fn_penalty"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if self.max_iter <= 0:
            raise ValueError(f"max_iter must be positive, got {self.max_iter}")

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "TrainSettings":
        known = {k: data[k] for k in cls.__dataclass_fields__ if k in data}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ValueError(f"unknown train settings: {', '.join(unknown)}")
        types = {"kind": str, "samples_per_action": int, "normalise": bool, "C": float, "fp_penalty": float,
                 "fn_penalty": float, "improvement_margin": float, "max_iter": int, "seed": int, "target": str,
                 "features": str, "target_scaling": str}
        return cls(**{k: types[k](v) for k, v in known.items()})

    def to_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass
class ActionModels:
    """The 35 per-action models as arrays: score(a, f) = w_a . (f - mean_a) / scale_a + b_a."""

    kind: str
    weights: np.ndarray        # (A, F)
    bias: np.ndarray           # (A,)
    mean: np.ndarray           # (A, F)
    scale: np.ndarray          # (A, F)
    action_ids: np.ndarray     # (A,) int
    normalised: bool = True
    provenance: list[str] = field(default_factory=list)   # JSON strings, oldest first
    feature_set: str = "paper"

    def __post_init__(self) -> None:
        self.weights = np.asarray(self.weights, dtype=float)
        self.bias = np.asarray(self.bias, dtype=float)
        self.mean = np.asarray(self.mean, dtype=float)
        self.scale = np.asarray(self.scale, dtype=float)
        self.action_ids = np.asarray(self.action_ids, dtype=np.int64)
        self._check()
        self._row = {int(a): i for i, a in enumerate(self.action_ids)}
        # folded form for fast scoring of all actions: score = f . W'^T + b'
        self._w = self.weights / self.scale
        self._b = self.bias - np.sum(self._w * self.mean, axis=1)

    def _check(self) -> None:
        a = len(self.action_ids)
        try:
            width = len(feature_names(self.feature_set))
        except FeatureSetError as exc:
            raise ModelError(str(exc)) from None
        if self.kind not in KINDS:
            raise ModelError(f"model kind {self.kind!r} unknown (expected {', '.join(KINDS)})")
        if self.action_ids.ndim != 1 or a == 0:
            raise ModelError(f"action_ids must be a non-empty vector, got shape {self.action_ids.shape}")
        if len(set(self.action_ids.tolist())) != a or np.any(self.action_ids < 0):
            raise ModelError("action_ids must be distinct non-negative ids")
        if np.any(self.action_ids >= ACTION_ID_LIMIT):
            raise ModelError(f"action_ids must be below {ACTION_ID_LIMIT} (got {int(self.action_ids.max())})")
        for name, expected in (("weights", (a, width)), ("mean", (a, width)),
                               ("scale", (a, width)), ("bias", (a,))):
            array = getattr(self, name)
            if array.shape != expected:
                raise ModelError(f"{name} has shape {array.shape}, expected {expected}")
            if not np.all(np.isfinite(array)):
                raise ModelError(f"{name} holds non-finite values")
        if np.any(self.scale <= 0):
            raise ModelError("scale must be positive")

    # --- scoring ------------------------------------------------------------------------------------
    def scores(self, features: np.ndarray) -> np.ndarray:
        """Scores of every action (in action_ids order) for one feature vector (F,), or (N, A) for (N, F)."""
        f = np.asarray(features, dtype=float)
        return f @ self._w.T + self._b

    def decision_function(self, X: np.ndarray, actions: np.ndarray | int) -> np.ndarray:
        """The score of action actions[i] for row X[i] (like scikit-learn's, one model per action)."""
        X = np.atleast_2d(np.asarray(X, dtype=float))
        actions = np.broadcast_to(np.asarray(actions), (len(X),))
        try:
            rows = np.array([self._row[int(a)] for a in actions], dtype=np.int64)
        except KeyError as exc:
            raise ValueError(f"the model has no action {exc.args[0]}") from None
        return np.einsum("ij,ij->i", X, self._w[rows]) + self._b[rows]

    def predict(self, X: np.ndarray, actions: np.ndarray | int) -> np.ndarray:
        """classify: True where an improvement is predicted; regress: the predicted reward change."""
        d = self.decision_function(X, actions)
        return d > 0 if self.kind == "classify" else d

    # --- files --------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> None:
        """Write the model as an .npz of plain arrays, atomically."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name, suffix=".tmp.npz", dir=path.parent)
        os.close(fd)
        try:
            np.savez(tmp, schema=np.array(MODEL_SCHEMA), version=np.array(MODEL_VERSION), kind=np.array(self.kind),
                     normalised=np.array(bool(self.normalised)), weights=self.weights, bias=self.bias,
                     mean=self.mean, scale=self.scale, action_ids=self.action_ids,
                     feature_names=np.array(feature_names(self.feature_set)), feature_set=np.array(self.feature_set),
                     provenance=np.array(self.provenance, dtype=str))
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)

    @classmethod
    def load(cls, path: str | Path, expect_features: str | None = None) -> "ActionModels":
        """Read and check a model file; every problem is a ModelError naming the file and the reason.
        `expect_features`: refuse a model of another feature set."""
        path = Path(path)
        if not path.is_file():
            raise ModelError(f"{path}: no such model file")
        with path.open("rb") as handle:
            magic = handle.read(4)
        if magic != b"PK\x03\x04":   # np.load would take anything else for a pickle
            kind = "a pickle" if magic[:1] == b"\x80" else "not a zip archive"
            raise ModelError(f"{path}: not a readable model file ({kind}; a model is an .npz of plain arrays)")
        try:
            with np.load(path, allow_pickle=False) as data:
                if not hasattr(data, "files"):
                    raise ModelError(f"{path}: not an .npz model file")
                missing = [k for k in ARRAYS if k not in data.files]
                if missing:
                    raise ModelError(f"{path}: not a snake_atomic model (missing {', '.join(missing)})")
                arrays = {k: data[k] for k in ARRAYS}
                arrays["feature_set"] = data["feature_set"] if "feature_set" in data.files else np.array("paper")
        except ModelError:
            raise
        except ValueError as exc:
            if "pickle" in str(exc).lower():
                raise ModelError(f"{path}: holds pickled objects; refusing to load (a model must be plain arrays)") from None
            raise ModelError(f"{path}: not a readable model file ({exc})") from None
        except Exception as exc:  # noqa: BLE001 - zip/npy errors come in many types; all mean "bad file"
            raise ModelError(f"{path}: not a readable model file ({type(exc).__name__}: {exc})") from None
        schema = str(arrays["schema"])
        if schema != MODEL_SCHEMA:
            raise ModelError(f"{path}: schema {schema!r}, expected {MODEL_SCHEMA!r}")
        try:
            version = int(arrays["version"])
        except (TypeError, ValueError):
            raise ModelError(f"{path}: version is not an integer") from None
        if version > MODEL_VERSION:
            raise ModelError(f"{path}: model version {version} is newer than this code reads ({MODEL_VERSION}); upgrade snake_atomic")
        if version < 1:
            raise ModelError(f"{path}: invalid model version {version}")
        feature_set = str(arrays["feature_set"])
        if feature_set not in FEATURE_SETS:
            raise ModelError(f"{path}: feature set {feature_set!r} unknown (known: {', '.join(FEATURE_SETS)})")
        if expect_features is not None and feature_set != expect_features:
            raise ModelError(f"{path}: the model uses the {feature_set!r} feature set, {expect_features!r} was asked for")
        names = [str(n) for n in np.atleast_1d(arrays["feature_names"])]
        expected = FEATURE_SETS[feature_set]
        if names != expected:
            raise ModelError(f"{path}: the model's {len(names)} features are not this code's {len(expected)} "
                             f"{feature_set!r} features (feature order differs)")
        try:
            return cls(kind=str(arrays["kind"]), weights=arrays["weights"], bias=arrays["bias"], mean=arrays["mean"],
                       scale=arrays["scale"], action_ids=arrays["action_ids"], normalised=bool(arrays["normalised"]),
                       provenance=[str(p) for p in np.atleast_1d(arrays["provenance"])], feature_set=feature_set)
        except ModelError as exc:
            raise ModelError(f"{path}: {exc}") from None
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{path}: malformed arrays ({exc})") from None

    def provenance_records(self) -> list[dict[str, Any]]:
        return [json.loads(p) for p in self.provenance]


# --- training -----------------------------------------------------------------------------------------

def labels(improvement: np.ndarray, pruned: np.ndarray, margin: float = 0.0) -> np.ndarray:
    """Classification target: the action improved the reward by more than `margin` and was not pruned."""
    return (np.asarray(improvement) > margin) & ~np.asarray(pruned, dtype=bool)


def sample_rows(actions: np.ndarray, action: int, limit: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of up to `limit` rows of `action` (all when limit is 0), sorted."""
    rows = np.flatnonzero(actions == action)
    if limit and len(rows) > limit:
        rows = np.sort(rng.choice(rows, size=limit, replace=False))
    return rows


def fit(X: np.ndarray, actions: np.ndarray, target: np.ndarray, settings: TrainSettings,
        action_ids: Sequence[int] | None = None, provenance: Sequence[dict[str, Any]] = ()) -> ActionModels:
    """Fit one scaler + linear SVM per action. `target`: booleans (classify) or reward changes (regress)."""
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.svm import LinearSVC, LinearSVR

    X = np.asarray(X, dtype=float)
    actions = np.asarray(actions)
    target = np.asarray(target)
    width = len(feature_names(settings.features))
    if X.ndim != 2 or X.shape[1] != width or len(actions) != len(X) or len(target) != len(X):
        raise ValueError(f"X must be (N, {width}) with N actions and targets; got {X.shape}, {actions.shape}, {target.shape}")
    ids = sorted(int(a) for a in (np.unique(actions) if action_ids is None else action_ids))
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
                        feature_set=settings.features)


def fit_prior(dataset: Any, settings: TrainSettings, action_ids: Sequence[int] | None = None) -> ActionModels:
    """The state-blind baseline: each action's score its mean target over the training rows (the same target,
    scaling and pruned-row rule as fit_dataset). With a tier-aware feature set it keeps two means per action,
    for a tier's last action and for the others (weight on tier_last), and is still blind to the state."""
    from snake_planner_node.core.features import TIER_AWARE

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


def _regression_target(dataset: Any, settings: TrainSettings) -> np.ndarray:
    """The regression target of fit_dataset: the settings' target, pruned rows clipped to <= 0 (they are
    never expanded: worth nothing more than the worst), then scaled as target_scaling says."""
    c = dataset.columns
    improvement = dataset.target(settings.target)
    target = np.where(c["pruned"], np.minimum(improvement, 0.0), improvement)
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
    from scipy.stats import rankdata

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


def fit_dataset(dataset: Any, settings: TrainSettings, action_ids: Sequence[int] | None = None,
                provenance: Sequence[dict[str, Any]] = ()) -> ActionModels:
    """Fit on a dataset.Dataset with the target the settings name."""
    c = dataset.columns
    if settings.kind == "classify":
        target = labels(dataset.target(settings.target), c["pruned"], settings.improvement_margin)
    else:
        target = _regression_target(dataset, settings)
    return fit(dataset.feature_matrix(settings.features), c["action"], target, settings, action_ids, provenance)
