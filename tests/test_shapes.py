"""The tapered superellipsoid (distances against a brute-force oracle) and the joint fit."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial import cKDTree

from pepperjax import InputError, stem
from pepperjax.geometry import Transform, rodrigues_to_matrix
from pepperjax.models import FruitModel
from pepperjax.shapes import (
    TWIN_PRIOR,
    JointSuperellipsoid,
    ShapePrior,
    Superellipsoid,
    fit_shape_pose,
    shape_coords,
    shape_from_coords,
    superellipsoid_model,
)

SHAPES = [
    dict(),
    dict(a=15.0, b=22.0, length=95.0, e1=0.3, e2=0.5, taper=0.6),
    dict(a=15.0, b=18.0, length=80.0, e1=1.0, e2=1.8, taper=0.5),
]
# a pointed profile under a strong taper is not convex: the tangent plane cuts the body
NONCONVEX = dict(a=15.0, b=18.0, length=70.0, e1=1.5, e2=1.9, taper=-0.5)


def _sp(x, p):
    return np.sign(x) * np.abs(x) ** p


def _even(t: np.ndarray, curve: np.ndarray, n: int) -> np.ndarray:
    """``n`` parameter values evenly spaced in arc length along ``curve(t)`` (rows)."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve, axis=0), axis=1))])
    return np.interp(np.linspace(0.0, s[-1], n), s, t)


def _quarters(lo: int, hi: int, per: int = 100_000) -> np.ndarray:
    """Angles from ``lo`` to ``hi`` quarter turns, dense at every multiple of pi/2 (where the
    signed powers have infinite slope)."""
    w = np.linspace(lo, hi, (hi - lo) * per + 1)
    k = np.minimum(np.floor(w), hi - 1)
    x = w - k
    return 0.5 * np.pi * (k + x**4 / (x**4 + (1.0 - x) ** 4))


def _parametric(m: Superellipsoid, n: int) -> np.ndarray:
    """Surface samples from the superquadric's own parametrization (independent of the ray
    code): ``X = c1^e1 c2^e2, Y = c1^e1 s2^e2, u = s1^e1`` (signed powers), then the taper;
    both parameters re-spaced evenly in arc length so the samples cover the surface."""
    a, b, L, e1, e2, k = (float(getattr(m, f)) for f in ("a", "b", "length", "e1", "e2", "taper"))
    t = _quarters(-1, 1)
    u = _sp(np.sin(t), e1)
    g = (1.0 + k * u) * _sp(np.cos(t), e1)
    eta = _even(t, np.stack([g * max(a, b), 0.5 * L * u], 1), n)
    t = _quarters(-2, 2)
    om = _even(t, np.stack([a * _sp(np.cos(t), e2), b * _sp(np.sin(t), e2)], 1), 2 * n)
    ee, oo = np.meshgrid(eta, om, indexing="ij")
    u = _sp(np.sin(ee), e1)
    f = 1.0 + k * u
    x = a * f * _sp(np.cos(ee), e1) * _sp(np.cos(oo), e2)
    y = b * f * _sp(np.cos(ee), e1) * _sp(np.sin(oo), e2)
    return np.stack([x, y, 0.5 * L * (1.0 + u)], -1)


def _oracle(m: Superellipsoid, n: int = 500, visible: bool = False):
    P = _parametric(m, n)
    gap = max(np.linalg.norm(np.diff(P, axis=0), axis=-1).max(),
              np.linalg.norm(np.diff(P, axis=1), axis=-1).max())  # fmt: skip
    P = P.reshape(-1, 3)
    if visible:
        P = P[P[:, 0] <= 0]
    return cKDTree(P), P, gap


@pytest.mark.parametrize("kw", [*SHAPES, NONCONVEX])
def test_distances_bracket_the_euclidean_distance(kw):
    m = Superellipsoid(**kw)
    tree, P, gap = _oracle(m)
    assert gap < 0.6  # the oracle resolves the surface to well under a millimetre
    rng = np.random.default_rng(0)
    Q = (P[rng.integers(len(P), size=1500)] + rng.normal(size=(1500, 3)) * 4.0).astype(np.float32)
    d_e, _ = tree.query(Q)  # >= the true distance, by at most the oracle's gap
    d_t = np.asarray(m.signed_distance(Q))
    d_r = np.asarray(m.radial_distance(Q))
    out = d_t > 0
    tol = gap + 1e-3
    convex = kw is not NONCONVEX
    slack = 1e-3 if convex else 0.3  # measured: 0.15 mm beyond d_E for NONCONVEX
    assert np.all(np.abs(d_t[out]) <= d_e[out] + slack)  # tangent plane: lower bound outside
    assert np.all(d_e[~out] <= np.abs(d_t[~out]) + tol)  # ... upper bound inside
    assert np.all(d_e <= d_r + tol)  # radial: an upper bound everywhere
    assert np.all(np.abs(d_t) <= d_r + 1e-3)
    near = d_e < 2.0
    assert np.median(np.abs(np.abs(d_t[near]) - d_e[near])) < 0.1  # first-order accurate
    # the oracle's own points are on the surface
    assert np.abs(np.asarray(m.signed_distance(P[:: 97].astype(np.float32)))).max() < 0.05


def test_visible_half_distance_and_grid():
    m = Superellipsoid(**SHAPES[1])
    assert isinstance(m, FruitModel)
    tree, P, gap = _oracle(m, visible=True)
    rng = np.random.default_rng(1)
    Q = (P[rng.integers(len(P), size=1000)] + rng.normal(size=(1000, 3)) * 3.0).astype(np.float32)
    Q = Q[Q[:, 0] <= 0]  # in front of the rim plane the visible half is the nearest part
    d_e, _ = tree.query(Q)
    d_v = np.asarray(m.surface_distance(Q))
    out = np.asarray(m.signed_distance(Q)) > 0
    assert np.all(d_v[out] <= d_e[out] + 1e-3)  # the brackets of the closed surface
    assert np.all(d_e[~out] <= d_v[~out] + gap + 1e-3)
    assert np.median(np.abs(d_v - d_e)) < 0.1
    # behind the fruit: at least as far as the rim plane
    behind = np.array([[5.0, 0.0, 40.0], [30.0, 10.0, 60.0]], np.float32)
    assert np.all(np.asarray(m.surface_distance(behind)) >= behind[:, 0] - 1e-4)
    pts, mask = m.grid(40)
    assert pts.shape == (1600, 3) and 0.5 * 1600 < int(mask.sum()) < 1600
    on = np.asarray(pts)[np.asarray(mask)]
    assert np.all(on[:, 0] <= 1e-6)
    assert np.abs(np.asarray(m.signed_distance(on))).max() < 0.05
    assert np.asarray(m.top_centre).tolist() == [0.0, 0.0, 95.0]


def test_shape_coords_round_trip_and_errors():
    m = Superellipsoid(**SHAPES[2])
    back = shape_from_coords(shape_coords(m))
    for f in ("a", "b", "length", "e1", "e2", "taper"):
        assert float(getattr(back, f)) == pytest.approx(float(getattr(m, f)), rel=1e-5)
    with pytest.raises(InputError, match="e1"):
        Superellipsoid(e1=2.5)
    with pytest.raises(InputError, match="taper"):
        Superellipsoid(taper=1.0)
    init = Transform.similarity(np.eye(3), 1.0, np.zeros(3))
    with pytest.raises(InputError, match="loss_scale_mm"):
        fit_shape_pose(np.zeros((5, 3)), init, TWIN_PRIOR, loss_scale_mm=0.0)
    with pytest.raises(InputError, match="sd_size"):
        superellipsoid_model(sd_size=-1.0)
    model = superellipsoid_model()
    assert isinstance(model, JointSuperellipsoid) and isinstance(model, FruitModel)
    assert float(model.length) == pytest.approx(86.4, abs=0.1)


# --- the joint fit (compiles a Levenberg-Marquardt solve: slow) ------------------------------

_TRUE = dict(a=17.0, b=21.0, length=92.0, e1=0.45, e2=0.8, taper=0.25)
_OM = jnp.array([0.3, -0.4, 0.2])
_T = jnp.array([250.0, 10.0, -30.0])


def _view(noise: float = 0.7):
    true = Superellipsoid(**_TRUE)
    R = rodrigues_to_matrix(_OM)
    Y, ym = true.grid(50)  # the visible half only: a partial view
    rng = np.random.default_rng(3)
    X = Y @ R.T + _T + jnp.asarray(rng.normal(size=Y.shape) * noise, jnp.float32)
    init = Transform.similarity(R @ rodrigues_to_matrix(jnp.array([0.05, 0.05, -0.05])),
                                jnp.array(1.05), _T + jnp.array([3.0, -3.0, 5.0]))  # fmt: skip
    prior = ShapePrior(mean=shape_coords(Superellipsoid()), sd=jnp.array([0.1] * 3 + [1.0] * 3))
    return true, R, X, ym, init, prior


_EXTENT = (1.0, 1.0, 1.0)  # the shipped extent term (configs/model/superellipsoid.yaml)


@pytest.mark.slow
def test_fit_recovers_shape_and_pose_from_a_noisy_partial_view():
    true, R, X, ym, init, prior = _view()
    fit = fit_shape_pose(X, init, prior, x_mask=ym, extent=_EXTENT)
    assert bool(fit.converged)
    m = fit.model
    truth = Transform.similarity(R, jnp.array(1.0), _T)
    cp_true = stem.cutting_point(truth, true, 10.0)
    err = float(jnp.linalg.norm(stem.cutting_point(fit.transform, m, 10.0) - cp_true))
    err0 = float(jnp.linalg.norm(stem.cutting_point(init, Superellipsoid(), 10.0) - cp_true))
    assert err < 3.0 < err0
    assert float(m.length) == pytest.approx(92.0, abs=2.0)
    assert float(m.b) == pytest.approx(21.0, abs=1.5)
    assert float(m.e1) == pytest.approx(0.45, abs=0.1)
    assert float(m.taper) == pytest.approx(0.25, abs=0.08)
    cos = float(jnp.dot(fit.transform.R[:, 2], R[:, 2]))
    assert np.degrees(np.arccos(min(cos, 1.0))) < 2.0


@pytest.mark.slow
def test_extent_term_keeps_a_short_fruit_short():
    """The points only touch the surface; without the extent term nothing stops the fitted
    ends from reaching past them. A fruit 16 mm shorter than the prior's mean, started from
    the prior-mean shape with the tips together: the surface term alone keeps the prior's length
    and puts the top (and cutting point) above the fruit; with the extent term the length and
    the cutting point follow the points."""
    true = Superellipsoid(**{**_TRUE, "length": 72.0})
    R = rodrigues_to_matrix(_OM)
    Y, ym = true.grid(50)
    rng = np.random.default_rng(4)
    X = Y @ R.T + _T + jnp.asarray(rng.normal(size=Y.shape) * 0.7, jnp.float32)
    init = Transform.similarity(R, jnp.array(1.0), _T)  # tips together, the prior's length
    prior = ShapePrior(mean=shape_coords(Superellipsoid(**{**_TRUE, "length": 88.0})),
                       sd=jnp.array([0.1] * 3 + [1.0] * 3))  # fmt: skip
    cp_true = stem.cutting_point(Transform.similarity(R, jnp.array(1.0), _T), true, 10.0)
    err, length = [], []
    for extent in (None, _EXTENT):
        fit = fit_shape_pose(X, init, prior, x_mask=ym, extent=extent)
        err.append(float(jnp.linalg.norm(stem.cutting_point(fit.transform, fit.model, 10.0)
                                          - cp_true)))  # fmt: skip
        length.append(float(fit.model.length))
    assert err[1] < 3.0 and length[1] == pytest.approx(72.0, abs=3.0)
    assert err[0] > 2 * err[1] and length[0] > length[1] + 5.0


def test_extent_residual_is_the_one_sided_overshoot_of_the_ends():
    from pepperjax.shapes._joint import _extent_residual

    z = np.array([3.0, 10.0, 40.0, 70.0])
    q = jnp.asarray(np.stack([np.zeros(4), np.zeros(4), z], -1), jnp.float32)
    w_hi = np.exp(z / 0.5) / np.exp(z / 0.5).sum()
    w_lo = np.exp(-z / 0.5) / np.exp(-z / 0.5).sum()
    hi, lo = float(w_hi @ z), float(w_lo @ z)  # soft ends: 70 and 3 to float precision
    r = np.asarray(_extent_residual(q, jnp.array(80.0), (1.0, 2.0, 0.5)))
    np.testing.assert_allclose(r, [(80.0 - hi - 1.0) / 2.0, (lo - 1.0) / 2.0], rtol=1e-5)
    r = np.asarray(_extent_residual(q, jnp.array(69.0), (1.0, 2.0, 0.5)))  # inside: no cost
    np.testing.assert_allclose(r, [0.0, (lo - 1.0) / 2.0], rtol=1e-5)
    assert _extent_residual(q, jnp.array(80.0), None).shape == (0,)


@pytest.mark.slow
def test_fit_gradients_against_finite_differences():
    _, _, X, ym, init, prior = _view()
    c = jnp.mean(X[ym], axis=0)

    def top(p):  # p = (shift x, y, z, scale about the centroid)
        Xs = (X - c) * p[3] + c + p[:3]
        fit = fit_shape_pose(Xs, init, prior, x_mask=ym, rtol=1e-6, atol=1e-6, max_steps=100,
                             n_fit=128)  # a small point budget: each LM step is cheap
        return stem.cutting_point(fit.transform, fit.model, 10.0)

    # One program: the value and one forward-mode derivative (the implicit JVP through the
    # second LM stage) along a direction given at run time, so one compile serves every column
    # and both finite-difference values (a batched jacfwd compiled ~25 % longer). The math is
    # the library's; only LLVM's optimisation is off (XLA's own passes still run): a shorter
    # compile for a few seconds more of running.
    value_and_jvp = jax.jit(lambda p, v: jax.jvp(top, (p,), (v,)),
                            compiler_options={"xla_backend_optimization_level": 0})
    p0, E = jnp.array([0.0, 0.0, 0.0, 1.0]), jnp.eye(4)
    J = np.stack([np.asarray(value_and_jvp(p0, E[i])[1]) for i in range(4)], axis=1)
    # moving every point moves the cutting point with it: d cp / d shift = I
    np.testing.assert_allclose(J[:, :3], np.eye(3), atol=0.03)
    # scaling the points about their centroid: implicit derivative against central differences
    h = 0.01
    fd = (np.asarray(value_and_jvp(p0 + h * E[3], E[3])[0])
          - np.asarray(value_and_jvp(p0 - h * E[3], E[3])[0])) / (2 * h)  # fmt: skip
    assert np.linalg.norm(J[:, 3] - fd) < 0.05 * np.linalg.norm(fd) + 0.5


@pytest.mark.slow
def test_pipeline_fits_the_superellipsoid_after_cpd(tiny_angle_test):
    from pepperjax import io, pipeline

    ds = io.open_dataset(tiny_angle_test)
    cfg = pipeline.PipelineConfig(
        model=superellipsoid_model(), cpd=pipeline.CPDParams(method="rigid")
    )
    for mid in list(ds.ids)[:2]:
        m = ds.get(mid)
        est = pipeline.estimate(m, cfg)
        assert est.fitted, est.reason
        assert "shape" in est.timings_s  # the fit ran after CPD
        err = np.linalg.norm(est.cutting_point - np.asarray(m.truth.cutting_point_mm))
        assert err < 10.0




@pytest.mark.slow
def test_estimate_with_the_superellipsoid_and_its_laplace_posterior(tiny_angle_test):
    """``model=superellipsoid posterior=laplace`` through the configured run (the study loop of
    ``pepperjax estimate``): the posterior of the joint fit is ok, finite and positive definite."""
    from pepperjax.config import compose, run_estimates, to_plain

    cfg = compose("estimate", [f"dataset.path={tiny_angle_test}", "dataset.limit=1",
                               "model=superellipsoid", "cpd.method=rigid", "posterior=laplace",
                               "progress=false"])  # fmt: skip
    rows = run_estimates(to_plain(cfg)).rows
    assert len(rows) == 1
    r = rows.iloc[0]
    assert r["status"] == "ok" and r["posterior_status"] == "ok"
    C = np.array([[r[f"cp_cov_{i}{j}" if i <= j else f"cp_cov_{j}{i}"] for j in "xyz"]
                  for i in "xyz"], float)  # fmt: skip
    assert np.all(np.isfinite(C))
    np.testing.assert_allclose(C, C.T)
    assert np.linalg.eigvalsh(C).min() > 0
    # the 12 parameters' posterior is proper: the cutting point's sds are a few mm, not huge
    assert 0.1 < np.sqrt(np.diag(C)).max() < 30.0
    assert 0.0 <= r["p_capture"] <= 1.0

@pytest.mark.slow
def test_the_model_picks_the_fruit_cluster_over_a_larger_leaf():
    """A fruit's visible half (500 points) behind a flat leaf patch (900 points, nearer the
    sensor): the shipped model fits both from their principal axes and picks the fruit; off,
    or with one qualifying cluster, it leaves the choice to the pipeline (-1). The fits are the
    shipped model's, at the padded size of the posterior test's fit (one compiled program)."""
    from pepperjax.config import compose, pipeline_config, to_plain

    model = pipeline_config(to_plain(compose("estimate", ["model=superellipsoid"]))).model
    rng = np.random.default_rng(5)
    Y, ym = Superellipsoid(**_TRUE).grid(50)
    fruit = np.asarray(Y)[np.asarray(ym)]
    fruit = fruit[rng.choice(len(fruit), 500, replace=False)] + [350.0, 0.0, -40.0]
    uv = rng.uniform([-30.0, -25.0], [30.0, 25.0], size=(900, 2))
    leaf = np.column_stack([300.0 + rng.normal(0.0, 0.5, 900), uv[:, 0], uv[:, 1]])
    P = np.concatenate([leaf, fruit + rng.normal(0.0, 0.5, fruit.shape)]).astype(np.float32)
    labels = np.repeat([0, 1], [900, 500])
    assert superellipsoid_model().pick_cluster(P, labels) == -1  # off by default
    assert model.pick_cluster(P, np.where(labels == 1, -1, 0)) == -1  # one cluster only
    assert model.pick_cluster(P, labels) == 1


# --- the Laplace posterior of the joint fit ---------------------------------------------------


class _Objective:
    """The fit's documented objective (module docstring of ``pepperjax.shapes._joint``), written
    out independently of the package's residual code, in float64: ``theta = (omega (rad),
    t (cm, about the points' centroid), z)``, ``R = R0 exp[omega]``, loss
    ``0.5 sum w^2 c^2 log(1 + d^2/c^2) + 0.5 |(z - mu) / sd|^2`` with ``d`` the signed distance
    of ``R^T (x - t)`` to the shape of ``z``; and the cutting point ``delta`` above the top."""

    def __init__(self, X, R0, prior, w, c, extent=None):
        self.X, self.R0, self.w, self.c, self.extent = X, R0, w, c, extent
        self.centre = X.mean(axis=0)
        self.mu, self.sd = np.asarray(prior.mean, float), np.asarray(prior.sd, float)

    def pose(self, th):
        from scipy.spatial.transform import Rotation

        return self.R0 @ Rotation.from_rotvec(th[:3]).as_matrix(), 10.0 * th[3:6] + self.centre

    @staticmethod
    def shape(z):
        sig = 1.0 / (1.0 + np.exp(-z[3:5]))
        return Superellipsoid(a=np.exp(z[0]), b=np.exp(z[1]), length=np.exp(z[2]),
                              e1=0.1 + 1.9 * sig[0], e2=0.1 + 1.9 * sig[1],
                              taper=0.9 * np.tanh(z[5]))  # fmt: skip

    def residuals(self, th):  # the signed square roots of the terms: data, then prior
        R, t = self.pose(th)
        d = np.asarray(self.shape(th[6:]).signed_distance((self.X - t) @ R))
        data = self.w * np.sign(d) * self.c * np.sqrt(np.log1p((d / self.c) ** 2))
        if self.extent is not None:  # the ends past the points' softmax-weighted ends
            margin, sd, tau = self.extent
            z = ((self.X - t) @ R)[:, 2]
            e_hi, e_lo = np.exp((z - z.max()) / tau), np.exp((z.min() - z) / tau)
            hi, lo = e_hi @ z / e_hi.sum(), e_lo @ z / e_lo.sum()
            gaps = np.array([np.exp(th[8]) - hi, lo]) - margin
            data = np.concatenate([data, np.maximum(gaps, 0.0) / sd])
        return np.concatenate([data, (th[6:] - self.mu) / self.sd])

    def loss(self, th):
        r = self.residuals(th)
        return 0.5 * float(r @ r)

    def cutting_point(self, th, delta):
        R, t = self.pose(th)
        return R @ np.array([0.0, 0.0, np.exp(th[8]) + delta]) + t


def _fd_hessian(f, x, h):
    n = len(x)
    H = np.zeros((n, n))
    E = np.eye(n) * h
    for i in range(n):
        for j in range(i, n):
            num = f(x + E[i] + E[j]) - f(x + E[i] - E[j]) - f(x - E[i] + E[j])
            H[i, j] = H[j, i] = (num + f(x - E[i] - E[j])) / (4 * h * h)
    return H


def _fd_jacobian(f, x, h):
    return np.stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(len(x))], axis=-1)


def _whitened(C, S):
    """``L^-1 C L^-T`` for ``S = L L^T``: the identity when ``C = S`` (every direction alike)."""
    Li = np.linalg.inv(np.linalg.cholesky(S))
    return Li @ C @ Li.T


def test_joint_laplace_against_finite_differences_of_the_objective():
    """At a known optimum (noise-free points of the prior-mean shape at a known pose: every
    residual is zero) the Laplace covariance is the inverse of the objective's Hessian by finite
    differences; away from an optimum (noisy points, perturbed pose and shape) its Gauss-Newton
    Hessian is ``J^T J`` of the residuals by finite differences. Both: the cutting point's
    covariance is the delta method's (finite-difference Jacobian) plus the stem distance's
    spread along the axis."""
    from pepperjax.shapes import JointFit, joint_laplace

    true = dict(a=17.0, b=19.0, length=88.0, e1=0.5, e2=1.1, taper=0.3)
    prior = ShapePrior(mean=shape_coords(Superellipsoid(**true)),
                       sd=jnp.array([0.1, 0.1, 0.1, 0.5, 0.8, 0.3]))  # fmt: skip
    R = np.asarray(rodrigues_to_matrix(_OM), float)
    with jax.enable_x64(True):  # the visible half's grid, on the surface to float64 precision
        m64 = Superellipsoid(**true)
        Y, ym = m64.grid(24)
        Y = np.asarray(Y)[np.asarray(ym)]
        assert np.abs(np.asarray(m64.signed_distance(Y))).max() < 1e-6
    noise, c, n_eff, delta, delta_sd = 2.0, 1.5, 30.0, 10.0, 3.0
    w = np.sqrt(n_eff / len(Y)) / noise
    rng = np.random.default_rng(5)
    for noisy in (False, True):
        X = Y @ R.T + np.asarray(_T, float)
        z, Rf, tf = np.asarray(prior.mean, float), R, np.asarray(_T, float)
        if noisy:
            X = X + rng.normal(size=X.shape)
            z = z + np.array([0.05, -0.05, 0.03, 0.2, -0.3, 0.1])
            Rf = R @ np.asarray(rodrigues_to_matrix(jnp.array([0.03, -0.02, 0.04])), float)
            tf = tf + np.array([1.0, -2.0, 1.5])
        X = X.astype(np.float32)
        fit = JointFit(model=shape_from_coords(jnp.asarray(z, jnp.float32)),
                       transform=Transform.similarity(Rf, 1.0, tf),
                       coords=jnp.asarray(z, jnp.float32), loss=jnp.array(0.0),
                       n_steps=jnp.array(0), converged=jnp.array(True))  # fmt: skip
        ext = _EXTENT if noisy else None  # the optimum: only the surface and the prior
        lap = joint_laplace(X, fit, prior, noise_mm=noise, loss_scale_mm=c, n_eff=n_eff,
                            n_fit=len(X), delta_mm=delta, delta_sd_mm=delta_sd,
                            extent=ext)  # fmt: skip
        assert lap.pd and np.all(np.isfinite(lap.theta_cov)) and np.all(np.isfinite(lap.cp_cov))
        with jax.enable_x64(True):
            obj = _Objective(np.asarray(X, float), Rf, prior, w, c, ext)
            theta = np.concatenate([np.zeros(3), (tf - obj.centre) / 10.0, z])
            np.testing.assert_allclose(lap.theta, theta, atol=1e-4)
            if not noisy:  # the optimum: the Hessian of the objective itself
                H = _fd_hessian(obj.loss, theta, 1e-3)
                g = _fd_jacobian(lambda th: np.array([obj.loss(th)]), theta, 1e-4)[0]  # noqa: B023
                assert np.abs(g).max() < 1e-4 * np.abs(H).max()  # stationary
            else:  # Gauss-Newton, both residual blocks
                J = _fd_jacobian(obj.residuals, theta, 1e-5)
                H = J.T @ J
            np.testing.assert_allclose(_whitened(np.linalg.inv(H), lap.theta_cov), np.eye(12),
                                       atol=0.02)  # fmt: skip
            Jcp = _fd_jacobian(lambda th: obj.cutting_point(th, delta), theta, 1e-5)  # noqa: B023
            a = Rf[:, 2]
            want = Jcp @ np.linalg.inv(H) @ Jcp.T + delta_sd**2 * np.outer(a, a)
            np.testing.assert_allclose(lap.cp, obj.cutting_point(theta, delta), atol=2e-3)
            np.testing.assert_allclose(lap.axis, a, atol=1e-6)
            np.testing.assert_allclose(_whitened(lap.cp_cov, want), np.eye(3), atol=0.02)


def test_fit_points_are_spread_evenly_over_the_valid_rows():
    from pepperjax.shapes._joint import _spread

    X = jnp.arange(3 * 1024, dtype=jnp.float32).reshape(1024, 3)
    for n_valid in (418, 37):
        mask = jnp.arange(1024) < n_valid
        for k in (n_valid, 512):
            Xs, n = _spread(X, mask, k)
            rows = np.asarray(Xs[:, 0]).astype(int) // 3
            assert int(n) == n_valid and np.all(rows < n_valid)
            np.testing.assert_array_equal(rows, np.arange(k) * n_valid // k)  # k = n: all once
