r"""Shape and pose fitted together: a robust least-squares fit of the surface distance.

Started from a CPD registration of the prior-mean model (``X ~ s R0 Y + t0``), the fit solves

.. math::

    \min_{\omega, t, z} \; \sum_n w^2 \rho_c\big(d(R^T (x_n - t); z)\big)
        + \sum_k \Big(\frac{z_k - \mu_k}{\sigma_k}\Big)^2,
    \qquad R = R_0 \exp[\omega]_\times,

with ``d`` the signed tangent-plane distance of :meth:`Superellipsoid.signed_distance`, the
Cauchy loss ``rho_c(d) = c^2 log(1 + d^2 / c^2)`` (written as a residual
``c u sqrt(log(1 + u^2) / u^2)``, ``u = d / c``, smooth at 0), the data weight
``w = sqrt(n_eff / n_valid) / noise_mm`` (neighbouring grid points are not independent: the
data count as ``n_eff`` independent points of standard deviation ``noise_mm``) and a Gaussian
prior on the shape coordinates ``z`` (:class:`ShapePrior`). The start is CPD's rotation and
translation with the prior-mean shape scaled by CPD's scale (for an affine fit, the polar factor
of ``B`` and ``cbrt |det B|``). Two stages: first the pose and one common scale of the start
shape (so that the shape does not absorb a pose error of the start), then pose and shape.

Extent term (optional, ``extent = (m, s, tau)``; shipped on in ``model=superellipsoid``). The
surface term only asks the points to lie on the surface, not the surface to stay near the
points: a shape longer than the fruit costs nothing where no point sees it, so the length
(and with it the top, where the cutting point sits) keeps the prior's value when the view shows
the tip and the sides. In the second stage two one-sided residuals
``max(0, g - m) / s`` are added, with ``g`` the fitted stem end's height ``length`` above the
points' soft top and the points' soft bottom above the fitted tip (``0``), along the fitted
axis in frame F; the soft ends are the means of the points' axial coordinates weighted by
``softmax(+-z / tau)``.

Solver: optimistix Levenberg-Marquardt; derivatives of the
solution (e.g. of the cutting point with respect to the points) by the implicit function theorem
(optimistix's ``ImplicitAdjoint``), so the fit is differentiable end to end.

The fitted model lives in its own frame F; the returned transform is a rigid motion (``s = 1``),
so :func:`pepperjax.stem.cutting_point` of ``(transform, model)`` is ``R top + t + delta R z``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Bool, Float

from .._errors import InputError
from ..geometry import Transform, polar_rotation, rodrigues_to_matrix
from ._superellipsoid import Superellipsoid

__all__ = ["JointFit", "ShapePrior", "fit_shape_pose", "shape_coords", "shape_from_coords"]

_E_LO, _E_HI = 0.1, 2.0  # exponent range (open)
_TAPER_MAX = 0.9


def shape_coords(model: Superellipsoid) -> Float[Array, " 6"]:
    """Unbounded coordinates ``z`` of a shape: ``log a, log b, log length, logit e1, logit e2,
    atanh taper`` (exponents mapped from ``(0.1, 2)``, taper from ``(-0.9, 0.9)``)."""

    def logit(e):
        s = (e - _E_LO) / (_E_HI - _E_LO)
        return jnp.log(s) - jnp.log1p(-s)

    return jnp.stack(
        [
            jnp.log(model.a),
            jnp.log(model.b),
            jnp.log(model.length),
            logit(model.e1),
            logit(model.e2),
            jnp.arctanh(model.taper / _TAPER_MAX),
        ]
    )


def shape_from_coords(z: Float[Array, " 6"]) -> Superellipsoid:
    """Inverse of :func:`shape_coords` (values are not range-checked under ``jit``)."""
    e1 = _E_LO + (_E_HI - _E_LO) * jax.nn.sigmoid(z[3])
    e2 = _E_LO + (_E_HI - _E_LO) * jax.nn.sigmoid(z[4])
    m = Superellipsoid.__new__(Superellipsoid)  # no concrete checks: z may be any real vector
    for name, v in zip(
        ("a", "b", "length", "e1", "e2", "taper"),
        (jnp.exp(z[0]), jnp.exp(z[1]), jnp.exp(z[2]), e1, e2, _TAPER_MAX * jnp.tanh(z[5])),
        strict=True,
    ):
        object.__setattr__(m, name, v)
    return m


class ShapePrior(eqx.Module):
    """Gaussian prior on the shape coordinates of :func:`shape_coords`.

    Attributes
    ----------
    mean, sd : (6,)
        Mean and standard deviation of ``log a, log b, log length, logit e1, logit e2,
        atanh taper``.
    corr_chol : (6, 6), optional
        Lower Cholesky factor of their correlation matrix (None: independent). The population's
        correlation ties the depth semi-axis ``a``, which a view of the front half constrains
        least, to the width ``b``, which it constrains best.
    """

    mean: Float[Array, " 6"]
    sd: Float[Array, " 6"]
    corr_chol: Float[Array, "6 6"] | None = None

    @property
    def model(self) -> Superellipsoid:
        """The prior-mean shape."""
        return shape_from_coords(self.mean)

    def residual(self, z: Float[Array, " 6"]) -> Float[Array, " 6"]:
        """Whitened prior residual: ``(z - mean) / sd``, decorrelated by ``corr_chol`` when set
        (the Cholesky factor ``C = L L^T`` of the correlation), so its squared norm is the
        Mahalanobis distance."""
        u = (z - self.mean) / self.sd
        if self.corr_chol is None:
            return u
        return jax.scipy.linalg.solve_triangular(self.corr_chol, u, lower=True)


class JointFit(eqx.Module):
    """Result of :func:`fit_shape_pose`.

    Attributes
    ----------
    model : Superellipsoid
        Fitted shape (frame F).
    transform : Transform
        Rigid motion F -> M (``s = 1``).
    coords : (6,)
        Fitted shape coordinates (:func:`shape_coords`).
    loss : ()
        Half the sum of squared residuals at the solution.
    n_steps : ()
        Levenberg-Marquardt steps taken (both stages).
    converged : () bool
        The solver stopped on its tolerances (not on ``max_steps``) with a finite solution.
    """

    model: Superellipsoid
    transform: Transform
    coords: Float[Array, " 6"]
    loss: Float[Array, ""]
    n_steps: Array
    converged: Bool[Array, ""]


def _cauchy_residual(d: Array, c: float) -> Array:
    """Residual whose square is the Cauchy loss ``c^2 log(1 + d^2/c^2)`` (same sign as ``d``)."""
    u = d / c
    u2 = u * u
    small = u2 < 1e-6
    g = jnp.where(small, 1.0 - 0.25 * u2, jnp.sqrt(jnp.log1p(u2) / jnp.where(small, 1.0, u2)))
    return c * u * g


def _start(init: Transform) -> tuple[Array, Array, Array]:
    """``(R0, t0, log scale)`` of a CPD transform (similarity or affine)."""
    if init.kind == "similarity":
        return init.R, init.t, jnp.log(init.s)
    R0 = polar_rotation(init.A)
    s = jnp.cbrt(jnp.abs(jnp.linalg.det(init.A)))
    return R0, init.t, jnp.log(s)


_T_UNIT = 10.0  # translation parameters in cm: comparable steps to the radians and logs


def _soft_extremes(z: Array, tau: float) -> tuple[Array, Array]:
    """Soft maximum and minimum of ``z``: means weighted by ``softmax(+-z / tau)`` (between
    the mean and the extreme, within about ``tau`` of it for a dense end; smooth)."""
    hi = jnp.sum(jax.nn.softmax(z / tau) * z)
    lo = jnp.sum(jax.nn.softmax(-z / tau) * z)
    return hi, lo


def _extent_residual(q: Array, length: Array, ext: tuple | None) -> Array:
    """The fitted ends beyond the points' ends along the axis (frame F, one-sided): the stem
    end ``length`` above the points' soft top and the tip ``0`` below their soft bottom, each
    less a margin, over a scale (``ext = (margin_mm, sd_mm, tau_mm)``; None: no term)."""
    if ext is None:
        return jnp.zeros(0, q.dtype)
    margin, sd, tau = ext
    hi, lo = _soft_extremes(q[:, 2], tau)
    gaps = jnp.stack([length - hi, lo]) - margin
    return jnp.maximum(gaps, 0.0) / sd


def _residuals(theta: Array, args: tuple) -> tuple[Array, Array]:
    X, R0, prior, w, c = args[:5]  # X: points relative to their centroid
    ext = args[5] if len(args) > 5 else None
    R = R0 @ rodrigues_to_matrix(theta[:3])
    t = _T_UNIT * theta[3:6]
    model = shape_from_coords(theta[6:])
    q = (X - t) @ R  # rows R^T (x - t)
    d = jax.vmap(model._signed_one)(q)
    data = w * _cauchy_residual(d, c)
    if ext is not None:
        data = jnp.concatenate([data, _extent_residual(q, model.length, ext)])
    return data, prior.residual(theta[6:])


_SCALE_DIRS = (1.0, 1.0, 1.0, 0.0, 0.0, 0.0)  # a common scale moves log a, log b, log L


def _residuals_pose(theta: Array, args: tuple) -> tuple[Array, Array]:
    """Stage 1: pose and one common scale of the start shape (``theta[6]``, a log scale)."""
    X, R0, prior, w, c, z0, ext = args
    z = z0 + theta[6] * jnp.asarray(_SCALE_DIRS, theta.dtype)
    return _residuals(jnp.concatenate([theta[:6], z]), (X, R0, prior, w, c, ext))


def _spread(X: Array, mask: Array, k: int) -> tuple[Array, Array]:
    """``k`` valid points evenly spread over the valid rows of ``X`` (repeats if fewer)."""
    n_valid = jnp.sum(mask)
    idx = jnp.nonzero(mask, size=X.shape[0], fill_value=0)[0]
    # integer division: a float quotient (XLA multiplies by the reciprocal) lands one row low
    # whenever ``i n / k`` is a whole number, so k = n_valid did not pick every row once
    pick = (jnp.arange(k, dtype=idx.dtype) * jnp.maximum(n_valid, 1).astype(idx.dtype)) // k
    return X[idx[pick]], n_valid


def _no_grad(tree):
    """``stop_gradient`` on the arrays of ``tree`` (Python numbers stay compile-time constants)."""
    keep = lambda a: a if isinstance(a, float | int) else jax.lax.stop_gradient(a)  # noqa: E731
    return jax.tree.map(keep, tree)


@eqx.filter_jit
def _fit(X, mask, init, prior, noise_mm, loss_scale_mm, n_eff, rtol, atol, max_steps, n_fit,
         ext=None, ext_stage1=False):
    R0, t0, log_s = _start(init)
    Xs, n_valid = _spread(X, mask, n_fit)
    centre = jnp.mean(Xs, axis=0)
    z0 = prior.mean + jnp.asarray(_SCALE_DIRS, X.dtype) * log_s
    theta0 = jnp.concatenate(
        [jnp.zeros(3, X.dtype), ((t0 - centre) / _T_UNIT).astype(X.dtype), z0.astype(X.dtype)]
    )
    w = jnp.sqrt(n_eff / n_fit) / noise_mm
    args = (Xs - centre, R0, prior, w, loss_scale_mm, ext)
    solver = optx.LevenbergMarquardt(rtol=rtol, atol=atol)
    # stage 1: pose and scale with the prior's shape (the shape must not absorb a pose error
    # of the start), stage 2: pose and shape
    # No derivatives through stage 1: it only supplies stage 2's start, and the implicit
    # adjoint's derivative of an optimum does not depend on the start (the same values and
    # derivatives; a forward-mode or reverse pass then traces one solve's rule, not two)
    sol1 = optx.least_squares(
        _residuals_pose, solver,
        jax.lax.stop_gradient(jnp.concatenate([theta0[:6], jnp.zeros(1, X.dtype)])),
        args=(*_no_grad((*args[:5], z0)), ext if ext_stage1 else None), max_steps=max_steps,
        throw=False,
    )
    theta1 = jnp.concatenate(
        [sol1.value[:6], z0 + sol1.value[6] * jnp.asarray(_SCALE_DIRS, X.dtype)]
    )
    theta1 = jnp.where(jnp.all(jnp.isfinite(theta1)), theta1, theta0)
    sol = optx.least_squares(
        _residuals, solver, theta1, args=args, max_steps=max_steps, throw=False
    )
    theta = sol.value
    R = R0 @ rodrigues_to_matrix(theta[:3])
    T = Transform.similarity(R, jnp.ones((), X.dtype), _T_UNIT * theta[3:6] + centre)
    data, pri = _residuals(theta, args)
    loss = 0.5 * (jnp.sum(data**2) + jnp.sum(pri**2))
    ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(theta)) & (n_valid > 0)
    return JointFit(
        model=shape_from_coords(theta[6:]),
        transform=T,
        coords=theta[6:],
        loss=loss,
        n_steps=sol1.stats["num_steps"] + sol.stats["num_steps"],
        converged=ok,
    )


def fit_shape_pose(
    X: Float[ArrayLike, "N 3"],
    init: Transform,
    prior: ShapePrior,
    *,
    x_mask: Bool[ArrayLike, " N"] | None = None,
    noise_mm: float = 2.0,
    loss_scale_mm: float = 3.0,
    n_eff: float = 100.0,
    rtol: float = 1e-4,
    atol: float = 1e-4,
    max_steps: int = 50,
    n_fit: int = 512,
    extent: tuple[float, float, float] | None = None,
    extent_stage1: bool = False,
) -> JointFit:
    """Fit a superellipsoid's shape and pose to surface points (module docstring).

    Parameters
    ----------
    X : (N, 3)
        Surface points in frame M (mm), e.g. the gridded target of the pipeline.
    init : Transform
        CPD's fit of ``prior.model`` (similarity or affine), F -> M.
    prior : ShapePrior
        Shape prior (and, through its mean, the start shape).
    x_mask : (N,) bool, optional
        False marks padding.
    noise_mm, loss_scale_mm, n_eff : float
        Point noise, Cauchy scale ``c`` and effective number of independent points.
    rtol, atol, max_steps
        Levenberg-Marquardt tolerances and step limit (static).
    n_fit : int
        Points the fit uses (static): that many valid points evenly spread over ``X``'s rows.
    extent : (margin_mm, sd_mm, tau_mm), optional
        The extent term of the second stage (module docstring; None: off).
    extent_stage1 : bool
        Also in the first stage (pose and common scale).

    Returns
    -------
    JointFit
        Never raises on a bad fit: see ``converged``.
    """
    X = jnp.asarray(X)
    if X.ndim != 2 or X.shape[-1] != 3:
        raise InputError("X", X, "must have shape (N, 3)")
    if not jnp.issubdtype(X.dtype, jnp.floating):
        X = X.astype(jnp.float32)
    mask = jnp.ones(X.shape[0], bool) if x_mask is None else jnp.asarray(x_mask, bool)
    if mask.shape != X.shape[:1]:
        raise InputError("x_mask", x_mask, f"expected shape ({X.shape[0]},)")
    if not isinstance(init, Transform):
        raise InputError("init", init, "expected a pepperjax.geometry.Transform")
    for name, v in (("noise_mm", noise_mm), ("loss_scale_mm", loss_scale_mm), ("n_eff", n_eff)):
        if not isinstance(v, jax.core.Tracer) and not (np.isfinite(v) and float(v) > 0):
            raise InputError(name, v, "must be a positive finite number")
    dt = X.dtype
    prior = jax.tree.map(lambda a: jnp.asarray(a, dt), prior)
    init = jax.tree.map(lambda a: jnp.asarray(a, dt), init)
    return _fit(X, mask, init, prior, jnp.asarray(noise_mm, dt), float(loss_scale_mm),
                jnp.asarray(n_eff, dt), float(rtol), float(atol), int(max_steps), int(n_fit),
                None if extent is None else tuple(float(v) for v in extent), bool(extent_stage1))

