r"""The superellipsoid as a pipeline model: CPD on the prior-mean shape, then shape and pose.

:class:`JointSuperellipsoid` is a :class:`pepperjax.models.FruitModel` (its frame, grid and
distance are those of the prior-mean :class:`Superellipsoid`, so CPD registers it as it registers
the cone) with one more method, :meth:`JointSuperellipsoid.refine`: the pipeline calls it with
CPD's transform and the gridded target and uses the fitted shape and rigid pose it returns for
the cutting point (eq. 3-22..3-24 with the fitted shape's top, ``s = 1``).

Cluster choice (:meth:`JointSuperellipsoid.pick_cluster`, on in ``model=superellipsoid``). When
the target segment's points fall into several DBSCAN clusters, the largest is not always the
fruit: an occluding leaf in front of it can give more points. The model fits itself to every
cluster of comparable size (from a start on the cluster's principal axis) and the pipeline fits
the one whose fit loss (the joint fit's objective: robust misfit, extent and shape prior) is
lowest.

Shape prior (:data:`TWIN_PRIOR`): the mean and spread of the superellipsoids fitted, pose fixed
in frame F, to dense surface samples of 40 fruits of the digital twin's population (20 ``piman``
and 20 ``bell`` shapes of :func:`pepperjax.sim.fruits.sample_population`, keys 1000 and 1001,
not the seeds of any test set); see :func:`population_prior`. It stands in for published pepper
dimensions, which this package does not have as shape parameters.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Bool, Float

from .._errors import InputError
from ..geometry import Transform
from ._joint import (
    JointFit,
    ShapePrior,
    _cauchy_residual,
    fit_shape_pose,
    shape_coords,
    shape_from_coords,
)
from ._posterior import PARAM_NAMES, JointLaplace, joint_laplace
from ._superellipsoid import Superellipsoid

__all__ = ["TWIN_PRIOR", "JointSuperellipsoid", "fruit_surface_samples", "population_prior",
           "superellipsoid_model"]

# population_prior(twin population, see the module docstring; docs/fruit_models.md has the
# command); order of shape_coords: log a, log b, log length, logit e1, logit e2, atanh taper.
# Mean shape: a 16.8, b 17.8, length 86.4 mm, e1 0.48, e2 1.12, taper 0.35.
TWIN_PRIOR = ShapePrior(
    mean=jnp.array([2.819, 2.881, 4.459, -1.393, 0.149, 0.405]),
    sd=jnp.array([0.133, 0.144, 0.103, 0.312, 1.096, 0.2]),
)


class JointSuperellipsoid(eqx.Module):
    """A superellipsoid model whose shape is fitted with the pose after CPD (module docstring).

    Parameters
    ----------
    prior : ShapePrior
        Shape prior; its mean is the shape CPD registers.
    noise_mm, loss_scale_mm, n_eff : float
        See :func:`pepperjax.shapes.fit_shape_pose`.
    discrepancy_mm : (3,)
        Standard deviation (depth, side, axis of the fruit, mm) of the constant discrepancy term
        :meth:`stem_posterior` adds to the Laplace posterior (docs/fruit_models.md).
    posterior_scale : float
        Factor on the Laplace posterior's standard deviations in :meth:`stem_posterior` (the
        fit's ``n_eff`` is an accuracy setting, not a calibrated one; fitted on training sets).
    extent : (margin_mm, sd_mm, tau_mm) or None
        The fit's extent term (:func:`pepperjax.shapes.fit_shape_pose`): the fitted ends may
        not reach past the points' soft ends along the axis by more than the margin.
    tol : float
        The fit's Levenberg-Marquardt ``rtol`` and ``atol``.
    cluster_pick : (min_points, min_share) or None
        Clusters :meth:`pick_cluster` compares: at least ``min_points`` points and
        ``min_share`` of the largest cluster's (None: the pipeline keeps the largest).
    """

    prior: ShapePrior
    noise_mm: float = eqx.field(static=True, default=2.0)
    loss_scale_mm: float = eqx.field(static=True, default=1.5)
    n_eff: float = eqx.field(static=True, default=30.0)
    discrepancy_mm: tuple[float, float, float] = eqx.field(static=True, default=(0.0, 0.0, 0.0))
    posterior_scale: float = eqx.field(static=True, default=1.0)
    extent: tuple[float, float, float] | None = eqx.field(static=True, default=None)
    tol: float = eqx.field(static=True, default=1e-4)
    cluster_pick: tuple[int, float] | None = eqx.field(static=True, default=None)

    @property
    def mean(self) -> Superellipsoid:
        """The prior-mean shape."""
        return self.prior.model

    @property
    def top_centre(self) -> Float[Array, " 3"]:
        return self.mean.top_centre

    @property
    def axis(self) -> Float[Array, " 3"]:
        return self.mean.axis

    @property
    def length(self) -> Float[Array, ""]:
        return self.mean.length

    def grid(self, n: int) -> tuple[Float[Array, "N 3"], Bool[Array, " N"]]:
        """The prior-mean shape's grid (:meth:`Superellipsoid.grid`)."""
        return self.mean.grid(n)

    def surface_distance(self, points: Float[ArrayLike, "N 3"]) -> Float[Array, " N"]:
        """The prior-mean shape's visible-half distance (:meth:`Superellipsoid.surface_distance`).
        """
        return self.mean.surface_distance(points)

    def refine_fit(
        self, transform: Transform, points: Float[ArrayLike, "N 3"]
    ) -> tuple[JointFit, Array, Array]:
        """The joint fit of :meth:`refine` and the padded points and mask it was run on."""
        P = np.asarray(points, np.float32)
        if P.ndim != 2 or P.shape[1] != 3 or len(P) == 0:
            raise InputError("points", points, "expected a non-empty (N, 3) cluster")
        n = len(P)
        X = np.zeros((-(-n // 1024) * 1024, 3), np.float32)
        X[:n] = P
        X[n:] = P.mean(axis=0)
        X, mask = jnp.asarray(X), jnp.asarray(np.arange(len(X)) < n)
        fit = fit_shape_pose(
            X, transform, self.prior, x_mask=mask,
            noise_mm=self.noise_mm, loss_scale_mm=self.loss_scale_mm, n_eff=self.n_eff,
            extent=self.extent, rtol=self.tol, atol=self.tol,
        )  # fmt: skip
        return fit, X, mask

    def axis_start(self, points: Float[ArrayLike, "N 3"]) -> Transform:
        """A start for the fit without CPD: :attr:`mean` with its axis on the points' principal
        axis (pointing up, ``+z`` of frame M), its visible half (``x < 0`` of frame F) towards
        the sensor (``-x`` of frame M), and its mid-length surface point at the points' centroid
        (the centre ``0.7 a`` behind it)."""
        P = np.asarray(points, float)
        c = P.mean(axis=0)
        _, V = np.linalg.eigh((P - c).T @ (P - c))
        u = V[:, -1] if V[2, -1] >= 0 else -V[:, -1]
        away = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.99 else np.array([0.0, 0.0, 1.0])
        ex = away - (away @ u) * u
        ex /= np.linalg.norm(ex)
        R = np.stack([ex, np.cross(u, ex), u], axis=1)
        t = c - R @ np.array([-0.7 * float(self.mean.a), 0.0, 0.5 * float(self.mean.length)])
        return Transform.similarity(jnp.asarray(R, jnp.float32), jnp.ones((), jnp.float32),
                                    jnp.asarray(t, jnp.float32))

    def pick_cluster(self, points: Float[ArrayLike, "N 3"], labels: ArrayLike) -> int:
        """The DBSCAN label (of ``labels``, one per row of ``points``, -1 noise) of the cluster
        this model fits best, or -1 (keep the largest) when :attr:`cluster_pick` is None or
        fewer than two clusters qualify (module docstring).

        Each qualifying cluster (:attr:`cluster_pick`), at most 1024 of its points (evenly
        strided; the fit's padded size, so no new compilation), is fitted from
        :meth:`axis_start` as :meth:`refine` fits; the lowest loss wins (non-finite: never).
        """
        if self.cluster_pick is None:
            return -1
        P = np.asarray(points, np.float32)
        lab = np.asarray(labels)
        if lab.shape != P.shape[:1] or not np.any(lab >= 0):
            return -1
        sizes = np.bincount(lab[lab >= 0])
        min_points, min_share = self.cluster_pick
        cand = np.flatnonzero((sizes >= min_points) & (sizes >= min_share * sizes.max()))
        if len(cand) < 2:
            return -1
        losses = []
        for k in cand:
            Q = P[lab == k]
            Q = Q[:: -(-len(Q) // 1024)]
            fit, _, _ = self.refine_fit(self.axis_start(Q), Q)
            loss = float(fit.loss)
            losses.append(loss if np.isfinite(loss) else np.inf)
        if not np.isfinite(min(losses)):
            return -1
        return int(cand[int(np.argmin(losses))])

    def refine(
        self, transform: Transform, points: Float[ArrayLike, "N 3"]
    ) -> tuple[Superellipsoid, Transform]:
        """Shape and rigid pose fitted to the cluster ``points`` (frame M) from CPD's
        ``transform`` of :attr:`mean`.

        The points (not the interpolated grid: its hull edges are chords off the surface) are
        padded to a multiple of 1024 rows, so clusters of similar size share one compiled fit.
        Returns ``(model, transform)`` for :func:`pepperjax.stem.estimate_stem`. A fit that did
        not converge keeps its last iterate (finite; the stem stage checks it).
        """
        fit, _, _ = self.refine_fit(transform, points)
        return fit.model, fit.transform

    def laplace(
        self, transform: Transform, points: Float[ArrayLike, "N 3"], *, delta_mm: float = 10.0,
        delta_sd_mm: float = 0.0,
    ) -> JointLaplace:
        """The fit of :meth:`refine` and its Laplace posterior (:func:`joint_laplace`: pose and
        shape together, carried to the cutting point; no discrepancy term)."""
        fit, X, mask = self.refine_fit(transform, points)
        return joint_laplace(X, fit, self.prior, x_mask=mask, noise_mm=self.noise_mm,
                             loss_scale_mm=self.loss_scale_mm, n_eff=self.n_eff,
                             delta_mm=delta_mm, delta_sd_mm=delta_sd_mm, extent=self.extent)

    def stem_posterior(self, estimate: Any, settings: Any, *, platform: Any = None) -> Any:
        """The ``posterior=laplace`` result (:class:`pepperjax.posterior.StemPosterior`) of a
        pipeline estimate made with this model: :meth:`laplace` from the estimate's CPD start,
        the stem distance's prior of ``settings.prior``, and this model's own constant
        discrepancy :attr:`discrepancy_mm` (depth, side, axis; the cone's fitted terms in
        ``settings`` do not apply to this model) added in the fruit's local frame. The cone's
        evidence features are not computed (NaN): a shipped touch rule sees the mean fit."""
        import time

        from ..posterior._discrepancy import Tails
        from ..posterior._evidence import FEATURES
        from ..posterior._model import local_frame
        from ..posterior._result import Diagnostics, PosteriorStatus, build_posterior

        t0 = time.perf_counter()
        pr = settings.prior
        lap = self.laplace(estimate.result.transform, estimate.points,
                           delta_mm=float(pr.delta_mean), delta_sd_mm=float(pr.delta_sd))
        status = PosteriorStatus.OK if lap.pd else PosteriorStatus.HESSIAN_NOT_PD
        pe = lap.cp if estimate.cutting_point is None else np.asarray(estimate.cutting_point)
        return build_posterior(
            "laplace", point_estimate=pe, axis_mean=lap.axis,
            local=np.asarray(local_frame(jnp.asarray(lap.axis))),
            discrepancy=(np.zeros(3), np.asarray(self.discrepancy_mm, float)), tails=Tails(),
            features=np.full(len(FEATURES), np.nan),
            capture_radius=settings.capture_radius_mm, platform=platform,
            theta_mean=lap.theta, theta_cov=lap.theta_cov, param_names=PARAM_NAMES,
            diagnostics=Diagnostics(status=status, seconds=time.perf_counter() - t0),
            cp_mean=lap.cp, cp_cov=self.posterior_scale**2 * lap.cp_cov, seed=settings.seed,
        )  # fmt: skip


def superellipsoid_model(
    a: float | None = None,
    b: float | None = None,
    length: float | None = None,
    e1: float | None = None,
    e2: float | None = None,
    taper: float | None = None,
    sd_size: float | None = None,
    sd_shape: float | None = None,
    noise_mm: float = 2.0,
    loss_scale_mm: float = 1.5,
    n_eff: float = 30.0,
    discrepancy_mm: Sequence[float] = (0.0, 0.0, 0.0),
    posterior_scale: float = 1.0,
    extent_margin_mm: float = 2.0,
    extent_sd_mm: float = 0.0,
    tol: float = 1e-4,
    cluster_pick_min_points: int = 0,
    cluster_pick_min_share: float = 0.15,
) -> JointSuperellipsoid:
    """A :class:`JointSuperellipsoid` from flat settings (the ``model=superellipsoid`` config).

    Defaults of the fit chosen on the development set (angle test seed 1, docs/fruit_models.md).
    Shape values left None take :data:`TWIN_PRIOR`'s mean; ``sd_size`` (of ``log a, log b,
    log length``) and ``sd_shape`` (of the exponents' and taper's coordinates) override its
    spread. ``extent_sd_mm`` > 0 turns on the fit's extent term (margin ``extent_margin_mm``,
    soft ends over 1 mm; 0: off); ``tol`` the fit's ``rtol`` and ``atol``.
    ``cluster_pick_min_points`` > 0 turns on :meth:`JointSuperellipsoid.pick_cluster` among the
    clusters of at least that many points and ``cluster_pick_min_share`` of the largest (0: off,
    the pipeline fits the largest cluster).
    """
    given = {"a": a, "b": b, "length": length, "e1": e1, "e2": e2, "taper": taper}
    base = TWIN_PRIOR.model
    values = {k: (float(getattr(base, k)) if v is None else v) for k, v in given.items()}
    mean = shape_coords(Superellipsoid(**values))  # range-checks the given values
    sd = np.asarray(TWIN_PRIOR.sd, np.float32).copy()
    for sl, v, name in ((slice(0, 3), sd_size, "sd_size"), (slice(3, 6), sd_shape, "sd_shape")):
        if v is not None:
            if not (np.isfinite(v) and v > 0):
                raise InputError(name, v, "must be a positive finite number")
            sd[sl] = v
    disc = tuple(float(v) for v in discrepancy_mm)
    if len(disc) != 3 or not all(np.isfinite(v) and v >= 0 for v in disc):
        raise InputError("discrepancy_mm", discrepancy_mm, "expected 3 finite values >= 0 (mm)")
    if not (np.isfinite(posterior_scale) and posterior_scale > 0):
        raise InputError("posterior_scale", posterior_scale, "must be a positive finite number")
    for name, v in (("extent_margin_mm", extent_margin_mm), ("extent_sd_mm", extent_sd_mm)):
        if not (np.isfinite(v) and v >= 0):
            raise InputError(name, v, "must be a finite number >= 0 (mm)")
    extent = (float(extent_margin_mm), float(extent_sd_mm), 1.0) if extent_sd_mm > 0 else None
    if not (np.isfinite(tol) and tol > 0):
        raise InputError("tol", tol, "must be a positive finite number")
    if int(cluster_pick_min_points) != cluster_pick_min_points or cluster_pick_min_points < 0:
        raise InputError("cluster_pick_min_points", cluster_pick_min_points,
                         "must be a whole number >= 0")
    if not (np.isfinite(cluster_pick_min_share) and 0 <= cluster_pick_min_share <= 1):
        raise InputError("cluster_pick_min_share", cluster_pick_min_share, "must be in [0, 1]")
    pick = ((int(cluster_pick_min_points), float(cluster_pick_min_share))
            if cluster_pick_min_points > 0 else None)
    return JointSuperellipsoid(ShapePrior(mean, jnp.asarray(sd)), float(noise_mm),
                               float(loss_scale_mm), float(n_eff), disc, float(posterior_scale),
                               extent, float(tol), pick)


def fruit_surface_samples(fruit: Any, spacing_mm: float = 1.5, n_max: int = 3000,
                          seed: int = 0) -> np.ndarray:
    """Points on a twin :class:`pepperjax.sim.fruits.Fruit`'s surface (its frame, mm).

    Lattice points within one spacing of the surface, projected onto it along the SDF's
    gradient (twice), kept where ``|sdf| < 0.05`` mm, at most ``n_max`` (a random subset).
    """
    sdf = fruit.prepared()
    L = float(fruit.length)
    r = float(fruit.max_radius) + 3.0
    g = np.arange(-r, r, spacing_mm)
    zz = np.arange(-3.0, L + 3.0, spacing_mm)
    P = np.stack(np.meshgrid(g, g, zz, indexing="ij"), -1).reshape(-1, 3).astype(np.float32)
    f = jax.jit(jax.vmap(sdf.sdf_local))
    gf = jax.jit(jax.vmap(jax.grad(sdf.sdf_local)))
    d = np.asarray(f(P))
    P = P[np.abs(d) < spacing_mm]
    for _ in range(2):
        d, gr = np.asarray(f(P)), np.asarray(gf(P))
        P = P - (d / np.maximum((gr * gr).sum(1), 1e-12))[:, None] * gr
    P = P[np.abs(np.asarray(f(P))) < 0.05]
    rng = np.random.default_rng(seed)
    if len(P) > n_max:
        P = P[rng.choice(len(P), n_max, replace=False)]
    return P


def _shape_residuals(z: Array, args: tuple) -> Array:
    Q, c = args
    m = shape_from_coords(z)
    return _cauchy_residual(jax.vmap(m._signed_one)(Q), c)


@eqx.filter_jit
def _fit_shape(Q: Array, z0: Array) -> Array:
    solver = optx.LevenbergMarquardt(rtol=1e-5, atol=1e-5)
    sol = optx.least_squares(_shape_residuals, solver, z0, args=(Q, 3.0), max_steps=200,
                             throw=False)
    return sol.value


def population_prior(fruits: Sequence[Any], *, sd_floor: Sequence[float] | None = None
                     ) -> tuple[ShapePrior, np.ndarray]:
    """Mean and spread of the superellipsoids fitted to fruits (frame F, pose fixed).

    Parameters
    ----------
    fruits : sequence of :class:`pepperjax.sim.fruits.Fruit`
        At the identity pose (their frame F: tip at 0, stem end at ``length`` on ``z``).
    sd_floor : (6,), optional
        Lower bounds of the spread (default 0.05 for the sizes, 0.2 for the shape coordinates).

    Returns
    -------
    (ShapePrior, coords (n, 6))
        The prior and the fitted coordinates of every fruit.
    """
    z0 = shape_coords(Superellipsoid())
    coords = []
    for fr in fruits:
        Q = jnp.asarray(fruit_surface_samples(fr))
        coords.append(np.asarray(_fit_shape(Q, z0)))
    Z = np.stack(coords)
    floor = np.asarray(sd_floor if sd_floor is not None else [0.05] * 3 + [0.2] * 3)
    sd = np.maximum(Z.std(axis=0, ddof=1), floor)
    return ShapePrior(jnp.asarray(Z.mean(axis=0), jnp.float32), jnp.asarray(sd, jnp.float32)), Z
