r"""Ranking likely misses for the touch check: a logistic model of "the cut misses" on the fit's
evidence features.

P(capture) from the posterior ranks the fruits by the whole predictive distribution, whose
centre and tails are calibrated for coverage, not for separating the fits that are more than a
capture radius off. A direct classifier does that better on the same observable features
(:data:`pepperjax.posterior.FEATURES`): on the twin's training scenes, cross-validated by seed,
a logistic model with the features' squares and pairwise products ranks the misses with AUC
0.79-0.86 against 0.76-0.80 for P(capture). It is a discriminative (frequentist) model fitted
by L2-penalized maximum likelihood (scikit-learn), not part of the posterior::

    P(miss | x) = sigmoid(w0 + w . phi(z)),   z = (x - x_mean) / x_scale,
    phi(z) = (z_1..z_F, z_i z_j for i <= j).

:func:`fit_miss_model` fits it; :func:`choose_miss_threshold` picks the check rule
``P(miss) > threshold`` of least expected cost on out-of-fold predictions (the stated costs of an
unchecked miss and of a check).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
from jaxtyping import Float

from .._errors import InputError

__all__ = [
    "MissModel",
    "caught_threshold",
    "choose_miss_threshold",
    "fit_miss_model",
    "quadratic_terms",
]


def quadratic_terms(z: np.ndarray) -> np.ndarray:
    """``phi(z)``: the ``F`` features, then ``z_i z_j`` for ``i <= j``; ``(..., F (F + 3) / 2)``."""
    z = np.asarray(z, float)
    i, j = np.triu_indices(z.shape[-1])
    return np.concatenate([z, z[..., i] * z[..., j]], axis=-1)


@dataclasses.dataclass(frozen=True)
class MissModel:
    """``P(miss | features)`` (module docstring) and the touch-check threshold on it.

    Attributes
    ----------
    features : tuple of str
        Names of the evidence features it reads, in this order.
    x_mean, x_scale : (F,)
        Standardization (training means and standard deviations).
    intercept : float
    weights : (F (F + 3) / 2,)
        On :func:`quadratic_terms` of the standardized features.
    threshold : float
        Check when ``P(miss) > threshold``.
    radius_mm : float
        What a miss is: the cut more than this far from the truth.
    """

    features: tuple[str, ...]
    x_mean: tuple[float, ...]
    x_scale: tuple[float, ...]
    intercept: float
    weights: tuple[float, ...]
    threshold: float = 0.5
    radius_mm: float = 15.0

    def __post_init__(self):
        f = len(self.features)
        if len(self.x_mean) != f or len(self.x_scale) != f:
            raise InputError("x_mean/x_scale", (self.x_mean, self.x_scale), f"need {f} values")
        if len(self.weights) != f * (f + 3) // 2:
            raise InputError("weights", len(self.weights), f"needs {f * (f + 3) // 2} values")
        if not np.all(np.asarray(self.x_scale, float) > 0):
            raise InputError("x_scale", self.x_scale, "must be > 0")
        if not 0.0 <= float(self.threshold) <= 1.0:
            raise InputError("threshold", self.threshold, "must be in [0, 1]")
        for name in ("x_mean", "x_scale", "weights"):
            object.__setattr__(self, name, tuple(float(v) for v in getattr(self, name)))
        object.__setattr__(self, "features", tuple(str(v) for v in self.features))
        object.__setattr__(self, "intercept", float(self.intercept))
        object.__setattr__(self, "threshold", float(self.threshold))

    def p_miss(self, features: np.ndarray) -> np.ndarray:
        """``P(miss)`` for features ``(F,)`` or ``(N, F)`` (non-finite values: the mean)."""
        z = (np.asarray(features, float) - np.asarray(self.x_mean)) / np.asarray(self.x_scale)
        z = np.clip(np.nan_to_num(z, nan=0.0), -6.0, 6.0)
        eta = self.intercept + quadratic_terms(z) @ np.asarray(self.weights)
        return np.asarray(1.0 / (1.0 + np.exp(-eta)))

    def needs_check(self, features: np.ndarray) -> np.ndarray:
        """``P(miss) > threshold``."""
        return np.asarray(self.p_miss(features) > self.threshold)

    def to_config(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        return {"kind": "miss_model", **{k: list(v) if isinstance(v, tuple) else v
                                         for k, v in d.items()}}  # fmt: skip

    @classmethod
    def from_config(cls, cfg: Any) -> MissModel:
        d = {k: tuple(v) if isinstance(v, list) else v for k, v in dict(cfg).items()}
        d.pop("kind", None)
        try:
            return cls(**d)
        except TypeError as err:
            raise InputError("touch_rule", sorted(d), f"unknown or missing keys: {err}") from err


def fit_miss_model(
    features: Float[np.ndarray, "N F"],
    miss: np.ndarray,
    names: Sequence[str],
    *,
    c: float = 0.3,
    threshold: float = 0.5,
    radius_mm: float = 15.0,
) -> MissModel:
    """Fit :class:`MissModel` on training fruits (L2-penalized logistic regression, inverse
    penalty ``c``, scikit-learn's lbfgs)."""
    from sklearn.linear_model import LogisticRegression

    X = np.asarray(features, float)
    y = np.asarray(miss, bool)
    if X.ndim != 2 or len(names) != X.shape[1] or len(y) != len(X):
        raise InputError("features/miss/names", (X.shape, y.shape, len(names)), "shapes differ")
    if y.all() or not y.any():
        raise InputError("miss", int(y.sum()), "needs both misses and captures to fit on")
    X = np.where(np.isfinite(X), X, np.nanmean(np.where(np.isfinite(X), X, np.nan), axis=0))
    mu, sd = X.mean(axis=0), X.std(axis=0)
    sd = np.where(sd > 1e-9, sd, 1.0)
    phi = quadratic_terms((X - mu) / sd)
    clf = LogisticRegression(C=float(c), max_iter=5000).fit(phi, y)
    return MissModel(tuple(names), tuple(mu), tuple(sd), float(clf.intercept_[0]),
                     tuple(clf.coef_[0]), threshold, radius_mm)  # fmt: skip


def choose_miss_threshold(
    p_miss: np.ndarray, miss: np.ndarray, *, cost_miss: float = 10.0, cost_check: float = 1.0
) -> float:
    """The threshold (check when ``P(miss) > threshold``) of least expected cost on (out-of-fold)
    predictions: ``cost_miss`` per unchecked miss, ``cost_check`` per check (a caught miss costs
    the check only). Ties go to the higher threshold (fewer checks)."""
    p = np.asarray(p_miss, float)
    m = np.asarray(miss, bool)
    cands = np.unique(np.concatenate([[-1e-9], p, [1.0]]))
    cost = np.array([cost_miss * np.sum(m & (p <= t)) + cost_check * np.sum(p > t) for t in cands])
    best = np.flatnonzero(cost == cost.min())[-1]
    return float(np.clip(cands[best], 0.0, 1.0))


def caught_threshold(p_miss: np.ndarray, miss: np.ndarray, caught: float = 0.9) -> float:
    """The highest threshold (check when ``P(miss) > threshold``) that sends at least the share
    ``caught`` of the (out-of-fold) misses to a check: the fewest checks for that share."""
    if not 0.0 < float(caught) <= 1.0:
        raise InputError("caught", caught, "must be in (0, 1]")
    p = np.asarray(p_miss, float)
    m = np.asarray(miss, bool)
    if not m.any():
        return 1.0
    ranked = np.sort(p[m])[::-1]
    k = int(np.ceil(float(caught) * len(ranked) - 1e-9))
    return float(np.clip(np.nextafter(ranked[k - 1], -np.inf), 0.0, 1.0))
