"""Tests of pepperjax.posterior: a toy posterior known by quadrature, gradients, decisions."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxtyping import TypeCheckError
from scipy.spatial.transform import Rotation

from pepperjax import InputError, Status
from pepperjax.geometry import Transform
from pepperjax.models import TruncatedCone
from pepperjax.pipeline import PoseEstimate
from pepperjax.posterior import (
    ChainTooShortWarning,
    Discrepancy,
    Emcee,
    Laplace,
    ModelOptions,
    PosteriorSettings,
    StemPrior,
    needs_touch_check,
    posterior_columns,
    stem_posterior,
)
from pepperjax.posterior._model import (
    batched_log_prob,
    cutting_point_of,
    initial_theta,
    log_prob,
    make_problem,
)
from pepperjax.posterior._result import capture_probability

CONE = TruncatedCone(16.0, 21.0, 85.0)
FULL = ModelOptions(n_points=256)  # one set of options: one compile of each kernel


def _pose(R, t):
    return Transform.similarity(np.asarray(R, np.float32), 1.0, np.asarray(t, np.float32))


def _cloud(seed=0, n_grid=24, sigma=3.0, R=None, t=(380.0, 5.0, 30.0)):
    """Cone surface points (frame F grid) carried into M, plus isotropic Gaussian noise."""
    rng = np.random.default_rng(seed)
    pts, m = CONE.grid(n_grid)
    pts = np.asarray(pts, float)[np.asarray(m)]
    R = np.eye(3) if R is None else R
    X = pts @ R.T + np.asarray(t) + rng.normal(0.0, sigma, pts.shape)
    return X, R, np.asarray(t, float)


# ----------------------------------------------------------------------------------------------
# the toy problem: translation only, exact posterior by quadrature on a grid


TOY = ModelOptions(translation_only=True, sigma=3.0, delta=10.0, w=0.0, n_points=1024)  # all
TOY_PRIOR = StemPrior(trans_sd=5.0)


@pytest.fixture(scope="module")
def toy():
    X, R, t = _cloud(seed=1)
    ref = _pose(R, t + np.array([1.0, -1.0, 0.5]))  # reference a little off
    problem = make_problem(X, ref, model=CONE, options=TOY, prior=TOY_PRIOR, seed=0)
    lap = stem_posterior(X, ref, model=CONE, options=TOY, prior=TOY_PRIOR, seed=0)
    # quadrature: 25^3 grid over +-5 std around the Laplace mean
    sd = np.sqrt(np.diag(lap.theta_cov))
    axes = [np.linspace(m - 5 * s, m + 5 * s, 25) for m, s in zip(lap.theta_mean, sd, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    lp = np.asarray(batched_log_prob(jnp.asarray(grid, jnp.float32), problem), float)
    w = np.exp(lp - lp.max())
    w /= w.sum()
    mean = w @ grid
    cov = (grid - mean).T @ ((grid - mean) * w[:, None])
    return SimpleNamespace(X=X, ref=ref, problem=problem, lap=lap, mean=mean, cov=cov)


def test_toy_laplace_matches_quadrature(toy):
    sd = np.sqrt(np.diag(toy.cov))
    assert np.all(np.abs(toy.lap.theta_mean - toy.mean) < 0.1 * sd)
    np.testing.assert_allclose(np.diag(toy.lap.theta_cov), np.diag(toy.cov), rtol=0.15)
    # the cutting point moves with t one-to-one: its covariance is the parameters'
    np.testing.assert_allclose(toy.lap.cov, toy.lap.theta_cov, rtol=1e-3, atol=1e-6)
    assert toy.lap.diagnostics.ok


@pytest.mark.parametrize("backend", ["jax", "emcee"])
def test_toy_emcee_matches_quadrature(toy, backend):
    # both backends run the stretch move (the JAX scan and the emcee library): same posterior
    post = stem_posterior(
        toy.X, toy.ref, method=Emcee(n_walkers=16, n_steps=1200, burn=200, backend=backend),
        model=CONE, options=TOY, prior=TOY_PRIOR, seed=3,
    )  # fmt: skip
    d = post.diagnostics
    assert d.ok and 0.2 < d.acceptance < 0.9 and d.ess > 200
    se = np.sqrt(np.diag(toy.cov) / d.ess)  # Monte Carlo standard error of the mean
    assert np.all(np.abs(post.theta_mean - toy.mean) < 4.0 * se)
    # the variance's relative MC error is ~ sqrt(2 / ESS)
    np.testing.assert_allclose(
        np.diag(post.theta_cov), np.diag(toy.cov), rtol=4 * np.sqrt(2 / d.ess)
    )
    assert post.samples.shape == (16 * 1000, 3)


def test_short_chain_warns(toy):
    with pytest.warns(ChainTooShortWarning):
        post = stem_posterior(
            # 20 kept steps against tau ~ 2 (both backends): 50 tau is out of reach for any seed
            toy.X, toy.ref, model=CONE, options=TOY, prior=TOY_PRIOR, seed=0,
            method=Emcee(n_walkers=8, n_steps=30, burn=10, min_tau_multiple=50.0),
        )  # fmt: skip
    assert post.diagnostics.status == "short_chain"


# ----------------------------------------------------------------------------------------------
# the full model


def test_gradient_matches_finite_differences_float64():
    """jax.grad of the log posterior vs central differences, in float64 (own process)."""
    code = textwrap.dedent(
        """
        import jax, numpy as np
        jax.config.update("jax_enable_x64", True)
        import jax.numpy as jnp
        from pepperjax.models import TruncatedCone
        from pepperjax.geometry import Transform
        from pepperjax.posterior import ModelOptions
        from pepperjax.posterior._model import make_problem, initial_theta, log_prob
        cone = TruncatedCone(16.0, 21.0, 85.0)
        pts, m = cone.grid(16)
        rng = np.random.default_rng(0)
        X = np.asarray(pts)[np.asarray(m)] + [380.0, 0.0, 20.0] + rng.normal(0, 3, (1, 3))
        X = X + rng.normal(0, 3.0, X.shape)
        ref = Transform.similarity(np.eye(3), 1.0, np.array([379.0, 1.0, 21.0]))
        pr = make_problem(X, ref, model=cone, options=ModelOptions(n_points=128))
        th = initial_theta(pr) + jnp.asarray(rng.normal(0, 0.02, 11))
        assert th.dtype == jnp.float64
        g = np.asarray(jax.jit(jax.grad(log_prob))(th, pr))
        E = 1e-6 * np.eye(th.size)
        f = jax.jit(jax.vmap(log_prob, in_axes=(0, None)))
        fd = (np.asarray(f(th + E, pr)) - np.asarray(f(th - E, pr))) / 2e-6
        err = np.max(np.abs(g - fd) / (1.0 + np.abs(fd)))
        print("ERR", err)
        assert err < 1e-4, (g, fd)
        """
    )
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         timeout=300)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    assert "ERR" in out.stdout


def test_vmapped_log_prob_equals_loop():
    X, R, t = _cloud(seed=2, n_grid=12)
    pr = make_problem(X, _pose(R, t), model=CONE, options=FULL)
    rng = np.random.default_rng(0)
    th = np.asarray(initial_theta(pr)) + rng.normal(0, 0.01, (5, 11))
    batched = np.asarray(batched_log_prob(jnp.asarray(th, jnp.float32), pr))
    one = jax.jit(log_prob)
    single = np.array([float(one(jnp.asarray(x, jnp.float32), pr)) for x in th])
    np.testing.assert_allclose(batched, single, rtol=1e-5)


def test_well_specified_cone_recovers_truth_and_roll_symmetry():
    """On a noisy cone (the model is right) the MAP cutting point is near the truth, and the
    likelihood does not change when the fruit turns about its own axis."""
    R = Rotation.from_euler("xy", [0.25, -0.15]).as_matrix()
    X, R, t = _cloud(seed=4, R=R)
    truth = R @ np.array([0.0, 0.0, 95.0]) + t
    post = stem_posterior(X, _pose(R, t + 3.0), model=CONE, options=FULL)
    assert post.diagnostics.ok
    assert np.linalg.norm(post.mean - truth) < 5.0
    pr = make_problem(X, _pose(R, t), model=CONE, options=FULL)
    base = np.asarray(initial_theta(pr))
    th = np.tile(base, (4, 1))
    th[:3, :3] = np.array([-0.3, 0.0, 0.3])[:, None] * R[:, 2]  # turns about the fruit axis
    th[3, :3] = 0.3 * np.array([1.0, 0.0, 0.0])  # a tilt of the same size
    lps = np.asarray(batched_log_prob(jnp.asarray(th, jnp.float32), pr))
    assert np.ptp(lps[:3]) < 0.5
    assert lps[3] < lps[1] - 50.0


def test_cutting_point_matches_stem_module():
    """cutting_point_of at the reference equals pepperjax.stem's eq. 3-22..3-24 for a rigid fit."""
    from pepperjax.stem import cutting_point

    R = Rotation.from_euler("xyz", [0.1, -0.2, 0.3]).as_matrix()
    ref = Transform.similarity(np.asarray(R, np.float32), 1.1, np.array([350.0, 4.0, 9.0]))
    cone = TruncatedCone()
    X, _, _ = _cloud(seed=0, n_grid=8)
    pr = make_problem(X, ref, model=cone, options=ModelOptions(infer_delta=False, delta=12.0,
                                                               n_points=256))
    got = np.asarray(cutting_point_of(initial_theta(pr), pr))
    np.testing.assert_allclose(got, np.asarray(cutting_point(ref, cone, 12.0)), atol=1e-3)


# ----------------------------------------------------------------------------------------------
# regions, decisions, columns


def test_regions_capture_and_platform(toy):
    lap = toy.lap
    e = lap.ellipsoid(0.9)
    assert e.contains(lap.mean) and not e.contains(lap.mean + 10 * e.axes.max())
    assert lap.contains(lap.mean, 0.5)
    # P(capture) of N(mean, cov) around its mean for a radius far larger than the spread
    assert lap.p_capture == pytest.approx(1.0)
    # analytic check: isotropic Gaussian, centre at the mean -> chi-square(3) CDF
    from scipy import stats

    p = capture_probability(np.zeros(3), 2.0, mean=np.zeros(3), cov=np.eye(3), n_draws=40000)
    assert p == pytest.approx(stats.chi2.cdf(4.0, 3), abs=0.01)
    Rp = Rotation.from_euler("z", 0.7).as_matrix()
    post = stem_posterior(toy.X, toy.ref, model=CONE, options=TOY, prior=TOY_PRIOR,
                          platform=_pose(Rp, [1.0, 2.0, 3.0]))  # fmt: skip
    np.testing.assert_allclose(post.cov_platform, Rp @ post.cov @ Rp.T, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(post.std("P"), np.sqrt(np.diag(post.cov_platform)))
    with pytest.raises(InputError, match="frame"):
        lap.std("Q")


def test_discrepancy_widens_and_decision_fires(toy):
    wide = Discrepancy(bias_mm=(0.0, 0.0, 0.0), std_mm=(10.0, 10.0, 20.0))
    post = stem_posterior(toy.X, toy.ref, model=CONE, options=TOY, prior=TOY_PRIOR,
                          discrepancy=wide)  # fmt: skip
    assert np.all(post.std() > toy.lap.std())
    assert post.p_capture < 0.9
    assert needs_touch_check(post, 0.9) and not needs_touch_check(toy.lap, 0.9)
    with pytest.raises(InputError, match="threshold"):
        needs_touch_check(post, 1.5)


def _estimate(points, cutting_point, status="ok"):
    return PoseEstimate(measurement_id="x", method="rigid", status=Status(status), points=points,
                        cutting_point=cutting_point, n_segment=len(points), n_cluster=len(points))


def test_posterior_columns(toy):
    est = _estimate(toy.X, toy.lap.point_estimate)
    cfg = {"method": "laplace", "options": {"translation_only": True, "sigma": 3.0, "w": 0.0,
           "n_points": 1024}, "prior": {"trans_sd": 5.0}}  # fmt: skip
    cols = posterior_columns(est, None, cfg)
    assert cols["cp_cov_frame"] == "M" and cols["posterior_status"] == "ok"
    C = np.array([[cols["cp_cov_xx"], cols["cp_cov_xy"], cols["cp_cov_xz"]],
                  [cols["cp_cov_xy"], cols["cp_cov_yy"], cols["cp_cov_yz"]],
                  [cols["cp_cov_xz"], cols["cp_cov_yz"], cols["cp_cov_zz"]]])  # fmt: skip
    assert np.all(np.linalg.eigvalsh(C) > 0)
    assert isinstance(cols["needs_touch_check"], bool) and 0 <= cols["p_capture"] <= 1
    settings = PosteriorSettings.from_config(cfg)
    assert posterior_columns(est, None, settings)["cp_cov_xx"] == pytest.approx(cols["cp_cov_xx"])
    none = posterior_columns(est, None, {"method": "none"})
    assert none["posterior_status"] == "none" and np.isnan(none["cp_cov_xx"])
    empty = posterior_columns(_estimate(toy.X[:5], None), None, cfg)
    assert empty["needs_touch_check"] is True and empty["posterior_status"] == "no_points"
    failed = posterior_columns(_estimate(toy.X, None, status="no_target"), None, cfg)
    assert failed["posterior_status"] == "not_fitted"


def test_strategies_and_settings():
    """The method is a strategy object; a config mapping builds the same settings."""
    s = PosteriorSettings.from_config({"method": "emcee", "emcee": {"n_walkers": 24,
                                       "n_steps": 300, "burn": 100}, "threshold": 0.8})  # fmt: skip
    assert s.method == Emcee(n_walkers=24, n_steps=300, burn=100) and s.threshold == 0.8
    assert PosteriorSettings.from_config({}).method == Laplace()
    assert PosteriorSettings.from_config({"method": "none"}).method is None
    per = PosteriorSettings.from_config({"discrepancy": {
        "rigid": {"kind": "constant", "bias_mm": [0, 0, 5], "std_mm": [1, 2, 3]},
        "affine": {"kind": "constant", "std_mm": [4, 4, 4]}}})  # fmt: skip
    assert per.discrepancy_for("rigid").std_mm == (1.0, 2.0, 3.0)
    assert per.discrepancy_for("affine").std_mm == (4.0, 4.0, 4.0)
    with pytest.raises(InputError, match="unknown setting"):
        PosteriorSettings.from_config({"laplace": {"max_stepz": 3}})
    with pytest.raises(InputError, match="kind"):
        PosteriorSettings.from_config({"discrepancy": {"kind": "magic"}})


def test_bad_input_names_the_field():
    X, R, t = _cloud(seed=0, n_grid=8)
    with pytest.raises(InputError, match="n_walkers"):
        Emcee(n_walkers=7)
    with pytest.raises((InputError, TypeCheckError), match="backend"):
        Emcee(backend="numpyro")
    with pytest.raises(InputError, match="n_walkers"):
        stem_posterior(X, _pose(R, t), method=Emcee(n_walkers=8))  # 11 parameters need >= 22
    # the type-check hook of the tests names the argument first; without it, InputError does
    with pytest.raises((InputError, TypeCheckError), match="points"):
        stem_posterior(np.zeros((5, 2)))
    with pytest.raises((InputError, TypeCheckError), match="reference"):
        stem_posterior(X, (R, t))  # a pair is not a Transform
    with pytest.raises((InputError, TypeCheckError), match="method"):
        stem_posterior(X, _pose(R, t), method="laplace")
    with pytest.raises(InputError, match="w="):
        ModelOptions(w=1.0)
    with pytest.raises(InputError, match="method"):
        posterior_columns(_estimate(X, None), None, {"method": "gibbs"})
    with pytest.raises((InputError, TypeCheckError), match="estimate"):
        posterior_columns(SimpleNamespace(points=X), None, {})
    pr = make_problem(X, _pose(R, t), options=FULL)
    assert np.isfinite(np.asarray(batched_log_prob(initial_theta(pr)[None], pr))).all()
