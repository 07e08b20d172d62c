"""The posterior of the stem cutting point: mean, covariance, credible ellipsoids, P(capture).

Frames: M (measurement, mm) always; P (angle-test platform, mm) when a map M -> P is given (a
:class:`pepperjax.geometry.Transform`, or a JAX-traceable callable on (N, 3) points such as
:func:`pepperjax.frames.platform_from_measurement`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from enum import StrEnum
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .._errors import InputError
from ..geometry import Transform
from ._discrepancy import Tails, radius2, scale_factors

__all__ = [
    "Diagnostics",
    "Ellipsoid",
    "PosteriorStatus",
    "StemPosterior",
    "capture_probability",
]

LEVELS = (0.5, 0.9, 0.95)


class PosteriorStatus(StrEnum):
    """How the inference went (str-valued: ``PosteriorStatus.OK == "ok"``).

    ``ok``; ``map_not_converged`` (BFGS stopped at its step budget); ``hessian_not_pd`` (a
    direction of negative curvature at the MAP: its absolute curvature was used);
    ``short_chain`` (fewer kept steps than ``min_tau_multiple`` autocorrelation times);
    ``non_finite_draws``.
    """

    OK = "ok"
    MAP_NOT_CONVERGED = "map_not_converged"
    HESSIAN_NOT_PD = "hessian_not_pd"
    SHORT_CHAIN = "short_chain"
    NON_FINITE_DRAWS = "non_finite_draws"


class Diagnostics(NamedTuple):
    """How the posterior was obtained.

    ``status`` is ``"ok"`` or a reason (``"short_chain"``, ``"map_not_converged"``,
    ``"hessian_not_pd"``, ...); ``tau`` the integrated autocorrelation time per parameter
    (steps, emcee), ``ess`` the effective sample size of the cutting point (min over its axes),
    ``acceptance`` the mean acceptance fraction, ``seconds`` the wall time.
    """

    status: PosteriorStatus = PosteriorStatus.OK
    n_steps: int = 0
    n_walkers: int = 0
    acceptance: float = float("nan")
    tau: np.ndarray | None = None
    ess: float = float("nan")
    seconds: float = float("nan")
    map_steps: int = 0

    @property
    def ok(self) -> bool:
        return self.status == "ok"


class Ellipsoid(NamedTuple):
    """``{x : (x - centre)^T cov^-1 (x - centre) <= radius2}``; ``axes`` are the semi-axis
    lengths (mm) along the columns of ``rotation``."""

    centre: np.ndarray
    cov: np.ndarray
    radius2: float
    axes: np.ndarray
    rotation: np.ndarray
    level: float

    def contains(self, point: Any) -> bool:
        d = np.asarray(point, float) - self.centre
        return bool(d @ np.linalg.solve(self.cov, d) <= self.radius2)


class StemPosterior(NamedTuple):
    """Posterior of the cutting point (mm) of one fruit.

    Attributes
    ----------
    method : str
        ``"emcee"`` or ``"laplace"``.
    mean, cov : (3,), (3, 3)
        In M, including the model-discrepancy term.
    samples : (S, 3) or None
        Posterior draws in M (emcee; discrepancy noise added), None for Laplace.
    point_estimate : (3,)
        The cutting point the robot will use (CPD's), in M; P(capture) is around it.
    capture_radius : float
        Radius of the cutter's capture region (mm); the cutter opens 30 mm.
    p_capture : float
        ``P(|cp_true - point_estimate| <= capture_radius)`` under the posterior.
    axis_mean : (3,)
        Posterior mean fruit axis (unit) in M.
    mean_platform, cov_platform, samples_platform, point_estimate_platform
        The same in the platform frame P, or None.
    theta_mean, theta_cov : (D,), (D, D)
        Parameter mean and covariance (see :func:`pepperjax.posterior.param_names`).
    theta_samples : (S, D) or None
    param_names : tuple of str
    diagnostics : Diagnostics
    model_mean, model_cov : (3,), (3, 3)
        The cutting point's moments under the model alone (no discrepancy term), M.
    local : (3, 3)
        The fruit's local frame (columns depth, side, axis) the discrepancy is expressed in.
    features : (F,) or None
        The fit's evidence features (:data:`pepperjax.posterior.FEATURES`).
    discrepancy_std : (3,)
        The discrepancy's scale along (depth, side, axis) for this fruit, mm.
    dof : float
        Degrees of freedom of the cutting point's distribution: ``inf`` Gaussian, finite a
        multivariate t of covariance ``cov`` (heavy tails from the discrepancy's per-fit scale,
        :class:`pepperjax.posterior.ScaleModel`); the regions use its quantiles.
    gross_weight, gross_ratio : float
        The two-scale mixture (:class:`pepperjax.posterior.ScaleModel` ``tails="mixture"``):
        ``(1 - w) N(mean, S) + w N(mean, rho^2 S)`` with ``S = cov / (1 - w + w rho^2)``, a fit
        of the fruit or (probability ``w``) a gross miss; ``w = 0``: no mixture. The regions
        use its quantiles.
    """

    method: str
    mean: np.ndarray
    cov: np.ndarray
    samples: np.ndarray | None
    point_estimate: np.ndarray
    capture_radius: float
    p_capture: float
    axis_mean: np.ndarray
    mean_platform: np.ndarray | None
    cov_platform: np.ndarray | None
    samples_platform: np.ndarray | None
    point_estimate_platform: np.ndarray | None
    theta_mean: np.ndarray
    theta_cov: np.ndarray
    theta_samples: np.ndarray | None
    param_names: tuple[str, ...]
    diagnostics: Diagnostics
    model_mean: np.ndarray
    model_cov: np.ndarray
    local: np.ndarray
    features: np.ndarray | None
    discrepancy_std: np.ndarray
    dof: float = math.inf
    gross_weight: float = 0.0
    gross_ratio: float = 1.0

    @property
    def tails(self) -> Tails:
        """The radial law of the cutting point about its mean (:class:`Tails`)."""
        return Tails(self.dof, self.gross_weight, self.gross_ratio)

    # -- regions ------------------------------------------------------------------------------
    def _frame(self, frame: str) -> tuple[np.ndarray, np.ndarray]:
        if frame == "M":
            return self.mean, self.cov
        if frame == "P":
            if self.mean_platform is None:
                raise InputError("frame", frame, "no platform transform was given")
            return self.mean_platform, self.cov_platform
        raise InputError("frame", frame, "must be 'M' or 'P'")

    def std(self, frame: str = "M") -> np.ndarray:
        """Per-axis standard deviation (mm) in ``frame``."""
        return np.sqrt(np.diag(self._frame(frame)[1]))

    def _scale(self, frame: str) -> tuple[np.ndarray, np.ndarray]:
        """``(mean, scale matrix)``: the covariance over :meth:`Tails.inflation` (a t's
        ``cov (dof - 2) / dof``, the mixture's core ``cov / (1 - w + w rho^2)``)."""
        mean, cov = self._frame(frame)
        return mean, cov / float(self.tails.inflation())

    def ellipsoid(self, level: float = 0.9, frame: str = "M") -> Ellipsoid:
        """The ``level`` credible ellipsoid: on (mean, scale matrix), radius from the chi-square
        quantile with 3 degrees of freedom (Gaussian), ``3 F(3, dof)`` (t) or the mixture's
        (:func:`pepperjax.posterior._discrepancy.radius2`); the highest-density region of each."""
        if not 0.0 < level < 1.0:
            raise InputError("level", level, "must be in (0, 1)")
        mean, cov = self._scale(frame)
        r2 = radius2(level, *self.tails)
        vals, vecs = np.linalg.eigh(cov)
        return Ellipsoid(mean, cov, r2, np.sqrt(np.clip(vals, 0, None) * r2), vecs, level)

    def mahalanobis2(self, point: Any, frame: str = "M") -> float:
        """Squared Mahalanobis distance of ``point`` from the posterior mean (in the scale
        matrix: the covariance for a Gaussian)."""
        mean, cov = self._scale(frame)
        d = np.asarray(point, float) - mean
        return float(d @ np.linalg.solve(cov, d))

    def contains(self, point: Any, level: float = 0.9, frame: str = "M") -> bool:
        """Whether ``point`` lies in the ``level`` credible ellipsoid."""
        return self.mahalanobis2(point, frame) <= radius2(level, *self.tails)

    def summary(self) -> str:
        """A few lines for printing (mm)."""
        m, s = self.mean, self.std()
        e90 = self.ellipsoid(0.9)
        lines = [
            f"cutting point ({self.method}) in M: "
            + ", ".join(f"{a}={v:.1f}+-{e:.1f}" for a, v, e in zip("xyz", m, s, strict=True))
            + " mm",
            f"robot's estimate: ({', '.join(f'{v:.1f}' for v in self.point_estimate)}) mm",
            "90 % region semi-axes: " + ", ".join(f"{a:.1f}" for a in e90.axes) + " mm",
            f"P(capture, r={self.capture_radius:g} mm) = {self.p_capture:.3f}",
            f"diagnostics: {self.diagnostics.status}",
        ]
        if self.mean_platform is not None:
            sp = self.std("P")
            lines.insert(
                1,
                "in P: "
                + ", ".join(
                    f"{a}={v:.1f}+-{e:.1f}"
                    for a, v, e in zip("xyz", self.mean_platform, sp, strict=True)
                )
                + " mm",
            )
        return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# builders shared by both methods


def capture_probability(
    centre: Any,
    radius: float,
    *,
    samples: np.ndarray | None = None,
    mean: np.ndarray | None = None,
    cov: np.ndarray | None = None,
    dof: float = math.inf,
    tails: Tails | None = None,
    n_draws: int = 20000,
    seed: int = 0,
) -> float:
    """``P(|X - centre| <= radius)`` for draws ``samples`` or ``X ~ N(mean, cov)`` (``dof``
    finite: the multivariate t of that covariance; ``tails``: that law, e.g. the two-scale
    mixture, of that covariance). Monte Carlo with ``n_draws`` seeded draws: standard error
    < 0.004."""
    if not radius > 0:
        raise InputError("capture_radius", radius, "must be a positive radius in mm")
    c = np.asarray(centre, float)
    if samples is None:
        L = np.linalg.cholesky(_psd(np.asarray(cov, float)))
        rng = np.random.default_rng(seed)
        law = Tails(dof) if tails is None else tails
        z = rng.standard_normal((n_draws, 3)) * scale_factors(rng, n_draws, law)[:, None]
        samples = np.asarray(mean, float) + z @ L.T
    return float(np.mean(np.linalg.norm(samples - c, axis=1) <= radius))


def _psd(cov: np.ndarray, floor: float = 1e-9) -> np.ndarray:
    cov = 0.5 * (cov + cov.T)
    vals, vecs = np.linalg.eigh(cov)
    return (vecs * np.maximum(vals, floor)) @ vecs.T


def platform_map(
    platform: Transform | Callable[[Array], Array] | None,
) -> tuple[Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray], np.ndarray]] | None:
    """``(apply (N, 3) -> (N, 3), jacobian (3,) -> (3, 3))`` of a map M -> P, or None."""
    if platform is None:
        return None
    if isinstance(platform, Transform):
        A = np.asarray(platform.A, float)
        return (lambda p: np.asarray(platform.apply(jnp.atleast_2d(jnp.asarray(p))), float)), (
            lambda x: A
        )
    if callable(platform):

        def apply(p):
            return np.asarray(platform(jnp.asarray(np.atleast_2d(p))), float).reshape(-1, 3)

        def jac(x):
            f = lambda q: jnp.reshape(platform(q[None, :]), (3,))  # noqa: E731
            return np.asarray(jax.jacfwd(f)(jnp.asarray(x, jnp.result_type(float))), float)

        return apply, jac
    raise InputError("platform", type(platform).__name__, "must be a Transform or a callable")


def build_posterior(
    method: str,
    *,
    point_estimate: np.ndarray,
    axis_mean: np.ndarray,
    local: np.ndarray,
    discrepancy: tuple[np.ndarray, np.ndarray],
    tails: Tails,
    features: np.ndarray | None,
    capture_radius: float,
    platform: Any,
    theta_mean: np.ndarray,
    theta_cov: np.ndarray,
    param_names: tuple[str, ...],
    diagnostics: Diagnostics,
    cp_samples: np.ndarray | None = None,
    cp_mean: np.ndarray | None = None,
    cp_cov: np.ndarray | None = None,
    theta_samples: np.ndarray | None = None,
    seed: int = 0,
) -> StemPosterior:
    """Add the discrepancy term ``(bias (3,), std (3,))`` (local frame; the scale of its
    ``tails``: Gaussian, a multivariate t or the two-scale mixture), compute P(capture) and the
    platform-frame moments."""
    Q = np.asarray(local, float)
    d_bias, d_std = (np.asarray(a, float) for a in discrepancy)
    b = Q @ d_bias
    C = Q @ np.diag(d_std**2) @ Q.T
    tails = Tails(*(float(v) for v in tails))
    inflate = float(tails.inflation())  # covariance = scale * this
    rng = np.random.default_rng(seed)
    if cp_samples is not None:
        model_mean = np.mean(cp_samples, axis=0)
        model_cov = np.cov(np.asarray(cp_samples, float), rowvar=False)
    else:
        model_mean, model_cov = np.asarray(cp_mean, float), np.asarray(cp_cov, float)
    if cp_samples is not None:
        s = np.asarray(cp_samples, float) + b
        if np.any(C != 0):
            z = rng.standard_normal(s.shape) * scale_factors(rng, len(s), tails)[:, None]
            s = s + z @ np.linalg.cholesky(_psd(inflate * C)).T
        mean, cov = s.mean(axis=0), np.cov(s, rowvar=False)
        p_cap = capture_probability(point_estimate, capture_radius, samples=s)
    else:
        s = None
        mean = np.asarray(cp_mean, float) + b
        cov = _psd(inflate * (np.asarray(cp_cov, float) + C))
        p_cap = capture_probability(
            point_estimate, capture_radius, mean=mean, cov=cov, tails=tails, seed=seed
        )
    pm = platform_map(platform)
    mp = cp = sp = pep = None
    if pm is not None:
        apply, jac = pm
        pep = apply(point_estimate)[0]
        if s is not None:
            sp = apply(s)
            mp, cp = sp.mean(axis=0), np.cov(sp, rowvar=False)
        else:
            J = jac(mean)
            mp, cp = apply(mean)[0], J @ cov @ J.T
    return StemPosterior(
        method=method,
        mean=mean,
        cov=cov,
        samples=s,
        point_estimate=np.asarray(point_estimate, float),
        capture_radius=float(capture_radius),
        p_capture=p_cap,
        axis_mean=np.asarray(axis_mean, float),
        mean_platform=mp,
        cov_platform=cp,
        samples_platform=sp,
        point_estimate_platform=pep,
        theta_mean=np.asarray(theta_mean, float),
        theta_cov=np.asarray(theta_cov, float),
        theta_samples=theta_samples,
        param_names=tuple(param_names),
        diagnostics=diagnostics,
        model_mean=model_mean,
        model_cov=model_cov,
        local=Q,
        features=None if features is None else np.asarray(features, float),
        discrepancy_std=d_std,
        dof=tails.dof,
        gross_weight=tails.gross_weight,
        gross_ratio=tails.gross_ratio,
    )
