r"""The Laplace posterior of the joint shape-and-pose fit, carried to the cutting point.

The fit of :func:`pepperjax.shapes.fit_shape_pose` minimises ``0.5 |r(theta)|^2`` over the
pose and the six shape coordinates, ``theta = (omega, t, z)`` (12 values): a robust data term
whose weight says the points count as ``n_eff`` independent ones of standard deviation
``noise_mm``, and the shape prior. Read as a negative log posterior, its Gauss-Newton Hessian
``H = J^T J`` (``J = jax.jacfwd(r)`` at the solution) gives the Laplace covariance ``H^-1`` of
pose and shape together; the delta method carries it to the cutting point
(``J_cp H^-1 J_cp^T``, ``J_cp = jax.jacfwd(cutting_point)``), plus the stem distance's own
spread ``delta_sd^2 a a^T`` along the fruit axis ``a``. The shape's uncertainty is thus part of
the cutting point's, not a discrepancy term; whatever discrepancy is still needed for calibrated
coverage is added by the caller (:meth:`pepperjax.shapes.JointSuperellipsoid.stem_posterior`).
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Bool, Float

from .. import stem
from ..geometry import Transform, rodrigues_to_matrix
from ._joint import _T_UNIT, JointFit, ShapePrior, _residuals, _spread, shape_from_coords

__all__ = ["JointLaplace", "joint_laplace"]

PARAM_NAMES = ("omega_x", "omega_y", "omega_z", "t_x", "t_y", "t_z", "log_a", "log_b",
               "log_length", "logit_e1", "logit_e2", "atanh_taper")


class JointLaplace(NamedTuple):
    """Laplace posterior of :func:`joint_laplace` (frame M, mm).

    ``cp`` and ``cp_cov`` the cutting point and its covariance (pose, shape and stem distance;
    no discrepancy term), ``axis`` the fitted fruit axis, ``theta`` / ``theta_cov`` the 12
    parameters (:data:`PARAM_NAMES`: rotation increment (rad), translation (cm, about the
    points' centroid), shape coordinates) and their covariance, ``pd`` whether the Gauss-Newton
    Hessian was positive definite.
    """

    cp: np.ndarray
    cp_cov: np.ndarray
    axis: np.ndarray
    theta: np.ndarray
    theta_cov: np.ndarray
    pd: bool


@eqx.filter_jit
def _core(X, mask, R0, t, coords, prior, noise_mm, loss_scale_mm, n_eff, n_fit, delta,
          extent=None):
    Xs, _ = _spread(X, mask, n_fit)
    centre = jnp.mean(Xs, axis=0)
    w = jnp.sqrt(n_eff / n_fit) / noise_mm
    args = (Xs - centre, R0, prior, w, loss_scale_mm, extent)
    theta = jnp.concatenate([jnp.zeros(3, X.dtype), (t - centre) / _T_UNIT, coords])

    def res(th):
        d, p = _residuals(th, args)
        return jnp.concatenate([d, p])

    def cp(th):
        R = R0 @ rodrigues_to_matrix(th[:3])
        T = Transform.similarity(R, jnp.ones((), X.dtype), _T_UNIT * th[3:6] + centre)
        return stem.cutting_point(T, shape_from_coords(th[6:]), delta)

    J = jax.jacfwd(res)(theta)
    return J.T @ J, jax.jacfwd(cp)(theta), cp(theta), R0[:, 2], theta


def joint_laplace(
    X: Float[ArrayLike, "N 3"],
    fit: JointFit,
    prior: ShapePrior,
    *,
    x_mask: Bool[ArrayLike, " N"] | None = None,
    noise_mm: float = 2.0,
    loss_scale_mm: float = 1.5,
    n_eff: float = 30.0,
    n_fit: int = 512,
    delta_mm: float = 10.0,
    delta_sd_mm: float = 0.0,
    extent: tuple[float, float, float] | None = None,
) -> JointLaplace:
    """Laplace posterior (module docstring) of a :func:`fit_shape_pose` result ``fit``.

    ``X``, ``x_mask``, ``prior`` and the fit's settings must be those the fit was run with (the
    same points are spread over ``n_fit`` rows); ``delta_mm`` / ``delta_sd_mm`` the stem
    distance and its standard deviation.
    """
    X = jnp.asarray(X, jnp.float32)
    mask = jnp.ones(X.shape[0], bool) if x_mask is None else jnp.asarray(x_mask, bool)
    dt = X.dtype
    prior = jax.tree.map(lambda a: jnp.asarray(a, dt), prior)
    H, Jcp, cp, axis, theta = _core(
        X, mask, jnp.asarray(fit.transform.R, dt), jnp.asarray(fit.transform.t, dt),
        jnp.asarray(fit.coords, dt), prior, jnp.asarray(noise_mm, dt), float(loss_scale_mm),
        jnp.asarray(n_eff, dt), int(n_fit), float(delta_mm),  # static: cutting_point's float
        None if extent is None else tuple(float(v) for v in extent),
    )  # fmt: skip
    H = np.asarray(H, float)
    H = 0.5 * (H + H.T)
    vals, vecs = np.linalg.eigh(H)
    pd = bool(np.all(vals > 0)) and bool(np.all(np.isfinite(vals)))
    vals = np.maximum(np.abs(vals), max(float(np.max(np.abs(vals))) * 1e-10, 1e-12))
    cov = (vecs / vals) @ vecs.T
    Jcp = np.asarray(Jcp, float)
    a = np.asarray(axis, float)
    cp_cov = Jcp @ cov @ Jcp.T + float(delta_sd_mm) ** 2 * np.outer(a, a)
    return JointLaplace(np.asarray(cp, float), cp_cov, a, np.asarray(theta, float), cov, pd)
