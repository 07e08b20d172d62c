"""Evidence features of one fit: what the measurement shows for or against the fitted cone.

Everything here is observable on the robot (no truth): the cloud, the fitted pose (the MAP of
the stem posterior's model, :mod:`pepperjax.posterior._model`), the robot's own cutting point and
what the pipeline's clustering saw (:class:`FitContext`). :class:`~pepperjax.posterior.ScaleModel`
turns them into the discrepancy's scale.

Features (:data:`FEATURES`, in this order)
------------------------------------------
``log_n_points``
    log of the cluster's point count.
``extent``
    the cloud's extent along the fitted axis (2-98 % quantiles) over the population's median
    length (:class:`~pepperjax.posterior.StemPrior`): how much of a fruit's height the points
    cover.
``visible_fraction``
    share of the front half of a population-median fruit at the fitted pose (lattice of
    :meth:`pepperjax.models.TruncatedCone.grid`) with a cloud point within 6 mm: how much of the
    model the measurement shows (the fitted dimensions themselves shrink to what is seen).
``explained``
    share of the cloud within 10 mm of the fitted surface: how much of the cluster the model
    explains.
``log_sigma``
    log of the fitted surface noise (mm): the fit's residual scale.
``log_shift``
    ``log(1 + |cp_map - cp_robot|)`` (mm): the posterior's best fit and the registration's
    cutting point disagree when the fit is poor.
``log_trace``
    log of the model posterior's cutting-point covariance trace (mm^2).
``inclination``
    the fitted axis's angle from M's z axis (rad).
``log_length``
    log of the fitted length over 85 mm (the population median).
``kept``
    cluster points over the target segment's points (what DBSCAN kept).
``split``, ``merged``
    the pipeline's DBSCAN flags (0/1).
``sag``
    the cluster's bulge across its long axis (mm): in the frame of its principal axes (long,
    across, normal), the normal coordinate fitted by a quadratic in the other two; ``sag`` =
    ``|c_across^2| (w / 2)^2`` with ``w`` the 5-95 % width across. A fruit's front is a half
    cylinder (a sag of about its radius); a leaf in front of it is nearly flat.
``plane_rms``
    RMS distance (mm) of the cluster from its best plane (the same flatness, unfitted).
``free_top``, ``seg_cover``
    the pipeline's scene checks of the registration (:func:`pepperjax.pipeline.scene_checks`):
    the share of the fitted model's top that the LIDAR saw through, and the share of the target
    segment the model's image footprint covers (NaN where the pipeline did not compute them).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from scipy.spatial import cKDTree

from ..models import TruncatedCone
from ._model import StemProblem, unpack

__all__ = ["FEATURES", "FitContext", "evidence_features"]

FEATURES = (
    "log_n_points",
    "extent",
    "visible_fraction",
    "explained",
    "log_sigma",
    "log_shift",
    "log_trace",
    "inclination",
    "log_length",
    "kept",
    "split",
    "merged",
    "sag",
    "plane_rms",
    "free_top",
    "seg_cover",
)

_NEAR_MM = 6.0
_EXPLAINED_MM = 10.0

# compiled once: eager JAX dispatches op by op (a few ms per fruit)
_unpack = eqx.filter_jit(unpack)


@eqx.filter_jit
def _surface_distance(r_bottom, r_top, length, points):
    return TruncatedCone(r_bottom, r_top, length).surface_distance(points)


@functools.lru_cache(maxsize=8)
def _typical_front(taper: float, r_top: float, length: float) -> np.ndarray:
    """Front-half grid points (F, mm) of a population-sized fruit (the prior's medians)."""
    typical = TruncatedCone(taper * r_top, r_top, length)
    grid, gmask = typical.grid(16)
    front = np.asarray(grid, float)[np.asarray(gmask)]
    front.setflags(write=False)
    return front


class FitContext(NamedTuple):
    """What the pipeline saw besides the cluster's points (:class:`pepperjax.pipeline.PoseEstimate`
    ``n_segment``, ``n_cluster``, its DBSCAN statuses and scene checks)."""

    n_segment: int = 0
    n_cluster: int = 0
    split: bool = False
    merged: bool = False
    free_top: float = math.nan
    seg_cover: float = math.nan


def _flatness(points: np.ndarray) -> tuple[float, float]:
    """``(sag, plane_rms)`` of a cloud (module docstring), mm."""
    c = points - points.mean(axis=0)
    if len(c) < 6:
        return math.nan, math.nan
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    e = c @ vt.T  # long, across, normal
    u, v = e[:, 0], e[:, 1]
    A = np.stack([np.ones_like(u), u, v, v * v, u * u, u * v], axis=1)
    coef = np.linalg.lstsq(A, e[:, 2], rcond=None)[0]
    lo, hi = np.quantile(v, [0.05, 0.95])
    return float(abs(coef[3]) * (0.5 * (hi - lo)) ** 2), float(np.sqrt(np.mean(e[:, 2] ** 2)))


def evidence_features(
    points: np.ndarray,
    problem: StemProblem,
    theta: np.ndarray,
    *,
    point_estimate: np.ndarray,
    cp: np.ndarray,
    cp_cov: np.ndarray,
    context: FitContext | None = None,
) -> np.ndarray:
    """The :data:`FEATURES` of one fit, ``(F,)`` float (module docstring).

    Parameters
    ----------
    points : (N, 3)
        The whole (finite) cloud in M, mm.
    problem, theta
        The fit's problem and its MAP (or posterior mean) parameters.
    point_estimate, cp, cp_cov
        The robot's cutting point, the model's (MAP) cutting point and its covariance (mm).
    context : FitContext, optional
        The pipeline's counts and flags (default: nothing removed, no flags).
    """
    ctx = FitContext() if context is None else context
    p = _unpack(jnp.asarray(theta, problem.t0.dtype), problem)
    R, t = np.asarray(p.R, float), np.asarray(p.t, float)
    length = float(p.length)
    pts = np.asarray(points, float)
    local = (pts - t) @ R
    # extent along the axis
    z = local[:, 2]
    pr = problem.prior
    extent = float(np.quantile(z, 0.98) - np.quantile(z, 0.02)) / pr.length_median
    # a population-sized fruit's front half at the fitted pose, seen from the cloud (the fitted
    # dimensions would shrink to what is visible)
    front = _typical_front(float(pr.taper_median), float(pr.r_top_median), float(pr.length_median))
    dist, _ = cKDTree(local).query(front, k=1)
    visible = float(np.mean(dist < _NEAR_MM))
    # the cloud, seen from the model (the full cone: mirrored points, as the likelihood), on the
    # fixed-size subsample (one compiled distance for every fruit)
    sub = (np.asarray(problem.points, float) - t) @ R
    sub[:, 0] = -np.abs(sub[:, 0])
    keep = np.asarray(problem.mask)
    d = np.asarray(_surface_distance(p.r_bottom, p.r_top, p.length,
                                     jnp.asarray(sub, problem.t0.dtype)), float)[keep]  # fmt: skip
    explained = float(np.mean(d < _EXPLAINED_MM))
    shift = float(np.linalg.norm(np.asarray(cp, float) - np.asarray(point_estimate, float)))
    trace = float(np.trace(np.asarray(cp_cov, float)))
    incl = float(math.acos(min(1.0, abs(float(R[2, 2])))))
    kept = ctx.n_cluster / ctx.n_segment if ctx.n_segment > 0 else 1.0
    sag, plane_rms = _flatness(pts)
    return np.array(
        [
            math.log(max(len(pts), 1)),
            extent,
            visible,
            explained,
            math.log(float(p.sigma)),
            math.log1p(shift),
            math.log(max(trace, 1e-6)),
            incl,
            math.log(length / 85.0),
            min(kept, 1.0),
            float(ctx.split),
            float(ctx.merged),
            sag,
            plane_rms,
            float(ctx.free_top),
            float(ctx.seg_cover),
        ]
    )
