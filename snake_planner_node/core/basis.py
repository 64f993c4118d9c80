"""A fixed nonlinear basis under the per-action linear SVMs: random Fourier features (Rahimi and Recht, 2007).

A linear model of the features cannot say "after phase 1 of a gait, phase 2 is good, unless the body is bent
this way": that is an interaction of the previous action, the joint angles and the terrain. Random Fourier
features approximate an RBF kernel, k(f, g) = exp(-gamma |z(f) - z(g)|^2) on standardised features z, with a
fixed map phi, so that a linear SVM on phi(f) is an approximate kernel SVM - and each action's model stays a
linear SVM over plain arrays:

    z(f)   = (f - center) / spread                     (one standardisation, over every training row)
    phi(f) = [f, sqrt(2 / n) cos(z(f) @ weights + offset)]   (the features themselves, then n cosines)

`weights` (F, n) and `offset` (n,) are drawn once when a model is fit (scikit-learn's RBFSampler: weights
~ N(0, 2 gamma), offset ~ U(0, 2 pi); training.fit_fourier_basis) and stored in the model file. Numpy only: a
search worker imports it, and the fit lives with the training code.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def fourier_features(features: np.ndarray, center: np.ndarray, spread: np.ndarray, weights: np.ndarray,
                     offset: np.ndarray) -> np.ndarray:
    """phi(f) = [f, sqrt(2 / n) cos(((f - center) / spread) @ weights + offset)] of one vector (F,) or rows (N, F)."""
    f = np.asarray(features, dtype=float)
    cosines = np.sqrt(2.0 / len(offset)) * np.cos(((f - center) / spread) @ weights + offset)
    return np.concatenate([f, cosines], axis=-1)


class BasisError(ValueError):
    """A basis whose arrays do not fit together or hold non-finite values."""


@dataclass(frozen=True)
class FourierBasis:
    """phi(f) = [f, sqrt(2 / n) cos(((f - center) / spread) @ weights + offset)]: F inputs, F + n outputs."""

    center: np.ndarray    # (F,)
    spread: np.ndarray    # (F,), positive
    weights: np.ndarray   # (F, n)
    offset: np.ndarray    # (n,)

    def __post_init__(self) -> None:
        for name in ("center", "spread", "weights", "offset"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        f, n = self.weights.shape if self.weights.ndim == 2 else (-1, -1)
        if n <= 0 or self.center.shape != (f,) or self.spread.shape != (f,) or self.offset.shape != (n,):
            raise BasisError(f"basis arrays do not fit: center {self.center.shape}, spread {self.spread.shape}, "
                             f"weights {self.weights.shape}, offset {self.offset.shape}")
        for name in ("center", "spread", "weights", "offset"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise BasisError(f"basis {name} holds non-finite values")
        if np.any(self.spread <= 0):
            raise BasisError("basis spread must be positive")

    @property
    def inputs(self) -> int:
        """F: the width of the features it takes."""
        return len(self.center)

    @property
    def components(self) -> int:
        """n: the cosines it adds."""
        return len(self.offset)

    @property
    def outputs(self) -> int:
        """F + n: the width of what the linear models see."""
        return self.inputs + self.components

    def transform(self, features: np.ndarray) -> np.ndarray:
        """phi of one feature vector (F,) -> (F + n,), or of rows (N, F) -> (N, F + n)."""
        return fourier_features(features, self.center, self.spread, self.weights, self.offset)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(center, spread, weights, offset): what fourier_features takes."""
        return self.center, self.spread, self.weights, self.offset
