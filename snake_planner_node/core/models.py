"""Per-action linear SVMs (paper section IV-D) as plain arrays: for each atomic action, a scaler (zero mean,
unit variance over that action's training rows) and a linear SVM's weights. This module is the model a
ranker scores with (numpy only: a search worker imports it); fitting one is snake_planner_node.core.training
(scikit-learn, scipy).

kind "classify": LinearSVC on the sign of the reward improvement (reward_after - node_reward > margin),
  with separate class weights for false positives (negatives' weight) and false negatives (positives').
kind "regress": LinearSVR on the reward change reward_after - node_reward (within one node this ranks the
  actions exactly as the predicted reward after would, since the node's reward is shared).
kind "rank": the 35 scorers fit jointly on the order of the actions inside each node (training.fit_ranking),
  as one pairwise ranking SVM or by a listwise loss (rank_loss); a score is comparable only with the other
  actions' scores at the same state.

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
basis (optional): a fixed map phi of the features (snake_planner_node.core.basis: the features, then random
  Fourier features of them) that every action's linear SVM sees instead of the features; the model file holds
  its arrays (basis_center, basis_spread, basis_weights, basis_offset). Without one, phi is the identity.

A model file is an .npz of plain arrays (see `save`), loaded with allow_pickle=False and checked before
use: a truncated file, a pickle, wrong shapes, other features or a newer version are refused.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from snake_config.files import atomic_path
from snake_planner_node.core.basis import BasisError, FourierBasis
from snake_planner_node.core.features import FEATURE_SETS, FeatureSetError, feature_names

MODEL_SCHEMA = "snake_atomic/svm_model"
MODEL_VERSION = 3           # 3: the optional basis arrays; 2: the feature_set array (versions 1-2 still load)
ACTION_ID_LIMIT = 1024      # an id beyond any action set: refused before it sizes an array (ids are 0..34)
KINDS = ("classify", "regress", "rank")
RANK_LOSSES = ("pairwise", "listwise")   # how kind "rank" is fit (training.fit_ranking)
TARGETS = ("one_step", "tier_value")
# How a regression target is put in one unit before the fit: "global" divides by its spread over all rows;
# "node_z" standardises it among the actions tried from the same state (subtract the node's mean, divide by
# its spread); "node_rank" replaces it by its rank among them (-0.5 worst .. +0.5 best, ties averaged).
TARGET_SCALINGS = ("global", "node_z", "node_rank")
ARRAYS = ("schema", "version", "kind", "normalised", "weights", "bias", "mean", "scale", "action_ids",
          "feature_names", "provenance")      # and "feature_set" (absent in version-1 files: "paper")
BASIS_ARRAYS = ("basis_center", "basis_spread", "basis_weights", "basis_offset")   # all or none (version 3)


class ModelError(ValueError):
    """A model file is unreadable, malformed, from a newer version, or does not fit this code."""


@dataclass
class ActionModels:
    """The 35 per-action models as arrays: score(a, f) = w_a . (phi(f) - mean_a) / scale_a + b_a, phi the
    basis (the identity without one)."""

    kind: str
    weights: np.ndarray        # (A, F)
    bias: np.ndarray           # (A,)
    mean: np.ndarray           # (A, F)
    scale: np.ndarray          # (A, F)
    action_ids: np.ndarray     # (A,) int
    normalised: bool = True
    provenance: list[str] = field(default_factory=list)   # JSON strings, oldest first
    feature_set: str = "paper"
    basis: FourierBasis | None = None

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
        if self.basis is not None:
            if self.basis.inputs != width:
                raise ModelError(f"the basis takes {self.basis.inputs} features, the {self.feature_set!r} set has {width}")
            width = self.basis.outputs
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
    def inputs(self, features: np.ndarray) -> np.ndarray:
        """What the linear models see of a feature vector (F,) or rows (N, F): phi(features)."""
        f = np.asarray(features, dtype=float)
        return f if self.basis is None else self.basis.transform(f)

    def scores(self, features: np.ndarray) -> np.ndarray:
        """Scores of every action (in action_ids order) for one feature vector (F,), or (N, A) for (N, F)."""
        return self.inputs(features) @ self._w.T + self._b

    def decision_function(self, X: np.ndarray, actions: np.ndarray | int) -> np.ndarray:
        """The score of action actions[i] for row X[i] (like scikit-learn's, one model per action)."""
        X = self.inputs(np.atleast_2d(np.asarray(X, dtype=float)))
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
        basis = {} if self.basis is None else {
            "basis_center": self.basis.center, "basis_spread": self.basis.spread,
            "basis_weights": self.basis.weights, "basis_offset": self.basis.offset}
        with atomic_path(path, suffix=".tmp.npz") as tmp:
            np.savez(tmp, schema=np.array(MODEL_SCHEMA), version=np.array(MODEL_VERSION), kind=np.array(self.kind),
                     normalised=np.array(bool(self.normalised)), weights=self.weights, bias=self.bias,
                     mean=self.mean, scale=self.scale, action_ids=self.action_ids,
                     feature_names=np.array(feature_names(self.feature_set)), feature_set=np.array(self.feature_set),
                     provenance=np.array(self.provenance, dtype=str), **basis)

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
                present = [k for k in BASIS_ARRAYS if k in data.files]
                if present and len(present) != len(BASIS_ARRAYS):
                    raise ModelError(f"{path}: a partial basis ({', '.join(present)}; a basis has "
                                     f"{', '.join(BASIS_ARRAYS)})")
                basis_arrays = {k: data[k] for k in present}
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
            basis = None if not basis_arrays else FourierBasis(
                center=basis_arrays["basis_center"], spread=basis_arrays["basis_spread"],
                weights=basis_arrays["basis_weights"], offset=basis_arrays["basis_offset"])
            return cls(kind=str(arrays["kind"]), weights=arrays["weights"], bias=arrays["bias"], mean=arrays["mean"],
                       scale=arrays["scale"], action_ids=arrays["action_ids"], normalised=bool(arrays["normalised"]),
                       provenance=[str(p) for p in np.atleast_1d(arrays["provenance"])], feature_set=feature_set,
                       basis=basis)
        except (ModelError, BasisError) as exc:
            raise ModelError(f"{path}: {exc}") from None
        except (TypeError, ValueError) as exc:
            raise ModelError(f"{path}: malformed arrays ({exc})") from None

    def provenance_records(self) -> list[dict[str, Any]]:
        """The provenance entries (what made the model, oldest first) as dicts."""
        return [json.loads(p) for p in self.provenance]
