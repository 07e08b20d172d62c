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


@pytest.mark.slow
def test_fit_recovers_shape_and_pose_from_a_noisy_partial_view():
    true, R, X, ym, init, prior = _view()
    fit = fit_shape_pose(X, init, prior, x_mask=ym)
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
def test_fit_gradients_against_finite_differences():
    _, _, X, ym, init, prior = _view()
    c = jnp.mean(X[ym], axis=0)

    def top(p):  # p = (shift x, y, z, scale about the centroid)
        Xs = (X - c) * p[3] + c + p[:3]
        fit = fit_shape_pose(Xs, init, prior, x_mask=ym, rtol=1e-6, atol=1e-6, max_steps=100)
        return stem.cutting_point(fit.transform, fit.model, 10.0)

    p0 = jnp.array([0.0, 0.0, 0.0, 1.0])
    # one forward-mode pass through both LM stages (implicit JVP): one compile for all four
    J = np.asarray(jax.jacfwd(top)(p0))
    # moving every point moves the cutting point with it: d cp / d shift = I
    np.testing.assert_allclose(J[:, :3], np.eye(3), atol=0.03)
    # scaling the points about their centroid: implicit derivative against central differences
    h = 0.01
    dp = jnp.array([0.0, 0.0, 0.0, h])
    fd = (np.asarray(top(p0 + dp)) - np.asarray(top(p0 - dp))) / (2 * h)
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
