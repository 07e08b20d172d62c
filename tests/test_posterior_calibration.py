"""Calibration of the stem posterior: the adaptive discrepancy, its fit, the coverage machinery,
the touch-check rule and the uncertainty notebook."""

from __future__ import annotations

import os
import runpy
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from pepperjax import InputError
from pepperjax.geometry import Transform, rodrigues_to_matrix
from pepperjax.models import TruncatedCone
from pepperjax.posterior import (
    FEATURES,
    Discrepancy,
    FitContext,
    ModelOptions,
    ScaleModel,
    calibration,
    fit_scale_model,
    stem_posterior,
)

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning:corner.*")

ROOT = Path(__file__).resolve().parents[1]
FAST = ModelOptions(n_points=256)


def test_coverage_when_the_model_is_right():
    """Noisy cones with the model's own shape (well specified, known sigma): the 90 % Laplace
    region must cover the true cutting point in most of 16 fruits, and the 50 % one in about
    half (binomial bounds at a ~1 % false-alarm rate)."""
    cone = TruncatedCone(15.0, 20.0, 80.0)
    pts, m = cone.grid(20)
    pts = np.asarray(pts, float)[np.asarray(m)]
    rng = np.random.default_rng(5)
    opts = ModelOptions(shape=False, infer_sigma=False, infer_delta=False, sigma=3.0, w=0.0,
                        n_points=256)  # fmt: skip
    m2 = []
    for i in range(16):
        om = rng.normal(0.0, 0.2, 3)
        R = np.asarray(rodrigues_to_matrix(om), float)
        t = np.array([380.0, 0.0, 0.0]) + rng.normal(0.0, 20.0, 3)
        X = pts @ R.T + t + rng.normal(0.0, 3.0, pts.shape)
        truth = R @ np.array([0.0, 0.0, 90.0]) + t
        R0 = R @ np.asarray(rodrigues_to_matrix(rng.normal(0, 0.02, 3)))
        ref = Transform.similarity(np.asarray(R0, np.float32), 1.0, t + rng.normal(0, 2, 3))
        post = stem_posterior(X, ref, model=cone, options=opts, seed=i)
        m2.append(post.mahalanobis2(truth))
    m2 = np.array(m2)
    assert np.mean(m2 <= stats.chi2.ppf(0.9, 3)) >= 10 / 16
    assert 2 / 16 <= np.mean(m2 <= stats.chi2.ppf(0.5, 3)) <= 14 / 16


def test_adaptive_term_widens_with_worse_evidence():
    """The same fruit seen whole and with its upper half hidden: the evidence features say the
    second fit is worse (fewer points, less of the model seen, shorter extent), and a scale
    model that falls with them widens its region; a constant term does not tell them apart."""
    cone = TruncatedCone(16.0, 21.0, 85.0)
    pts, m = cone.grid(30)
    pts = np.asarray(pts, float)[np.asarray(m)]
    rng = np.random.default_rng(1)
    t = np.array([380.0, 5.0, 30.0])
    whole = pts + t + rng.normal(0.0, 3.0, pts.shape)
    hidden = whole[pts[:, 2] < 40.0]
    ref = Transform.similarity(np.eye(3, dtype=np.float32), 1.0, t + 2.0)
    names = ("visible_fraction", "extent", "log_n_points", "kept", "merged")
    term = ScaleModel(features=names, bias_mm=(0, 0, 0), log_std0=(1.0, 1.0, 1.0),
                      weights=(-0.5, -0.5, -0.2, -0.3, 0.5), x_mean=(0.9, 1.0, 6.0, 0.9, 0.1),
                      x_scale=(0.1, 0.2, 0.5, 0.1, 0.3))  # fmt: skip
    a = stem_posterior(whole, ref, model=cone, options=FAST, discrepancy=term,
                       context=FitContext(len(whole), len(whole)))  # fmt: skip
    b = stem_posterior(hidden, ref, model=cone, options=FAST, discrepancy=term,
                       context=FitContext(len(hidden), len(hidden)))  # fmt: skip
    fa, fb = (dict(zip(FEATURES, p.features, strict=True)) for p in (a, b))
    assert fb["visible_fraction"] < fa["visible_fraction"] - 0.2
    assert fb["extent"] < fa["extent"] - 0.2 and fb["log_n_points"] < fa["log_n_points"]
    assert np.all(b.discrepancy_std > 1.5 * a.discrepancy_std)
    assert np.trace(b.cov) > 2.0 * np.trace(a.cov) and b.p_capture <= a.p_capture
    # the pipeline's flags: a merged cluster with half its segment thrown away is worse again
    c = stem_posterior(hidden, ref, model=cone, options=FAST, discrepancy=term,
                       context=FitContext(2 * len(hidden), len(hidden), merged=True))  # fmt: skip
    assert np.all(c.discrepancy_std > b.discrepancy_std)
    const = Discrepancy(std_mm=(3.0, 3.0, 3.0))
    pa = stem_posterior(whole, ref, model=cone, options=FAST, discrepancy=const)
    pb = stem_posterior(hidden, ref, model=cone, options=FAST, discrepancy=const)
    np.testing.assert_allclose(pa.discrepancy_std, pb.discrepancy_std)


def _synthetic_rows(n, seed, *, c=(1.0, 1.5, 0.5), beta=(0.8, -0.5), bias=(1.0, -2.0, 4.0)):
    """A posterior table whose residuals follow the scale model exactly: two informative
    features, the others noise; V = 1 mm^2 per axis; Q = identity."""
    rng = np.random.default_rng(seed)
    X = rng.normal(0.0, 1.0, (n, 12))  # the first 12 features (the draws of before), then
    log_s = np.asarray(c) + (X[:, :2] @ np.asarray(beta))[:, None]
    r = np.asarray(bias) + rng.normal(0.0, 1.0, (n, 3)) * np.sqrt(np.exp(2 * log_s) + 1.0)
    mean = rng.normal(0.0, 50.0, (n, 3))
    X = np.concatenate([X, rng.normal(0.0, 1.0, (n, len(FEATURES) - 12))], axis=1)  # the rest
    return pd.DataFrame(dict(
        id=[f"f{i}" for i in range(n)], dataset=f"seed{seed}", cpd_method="rigid", status="ok",
        scenario=np.where(X[:, 0] > 0, "worse", "better"), err_mm=np.linalg.norm(r, axis=1),
        residual=list(r), V=[np.eye(3).ravel()] * n, features=list(X), Q=[np.eye(3).ravel()] * n,
        mean=list(mean), truth=list(mean + r), robot=list(mean),
    )), X, log_s  # fmt: skip


def test_scale_model_fit_recovers_known_parameters():
    df, X, _ = _synthetic_rows(1500, seed=0)
    a = calibration._arrays(df)
    fit = fit_scale_model(a["r"], a["V"], X, FEATURES, ridge=1.0, level=None, heavy_tails=False)
    # weights on the standardized features: beta * sd(x) (sd ~ 1 here)
    w = np.asarray(fit.weights) / np.asarray(fit.x_scale)
    assert w[0] == pytest.approx(0.8, abs=0.06) and w[1] == pytest.approx(-0.5, abs=0.06)
    assert np.all(np.abs(w[2:]) < 0.08)
    c_hat = np.asarray(fit.log_std0) - np.asarray(fit.x_mean) @ w
    np.testing.assert_allclose(c_hat, [1.0, 1.5, 0.5], atol=0.1)
    np.testing.assert_allclose(fit.bias_mm, [1.0, -2.0, 4.0], atol=0.4)
    with pytest.raises(InputError, match="too few"):
        fit_scale_model(a["r"][:10], a["V"][:10], X[:10], FEATURES)


def test_study_on_synthetic_rows_is_calibrated_held_out():
    """Fit on one seed, report on another: the scale model covers at its levels on the held-out
    rows within binomial bounds, in both feature groups; the constant term under-covers the
    worse group and over-covers the better one."""
    train, _, _ = _synthetic_rows(600, seed=1)
    test, _, _ = _synthetic_rows(600, seed=2)
    res = calibration.run_study(train, test, features=FEATURES)
    assert all(t["scale_model"].dof > 20 for t in res.terms.values())  # Gaussian data
    cov = res.coverage.set_index(["kind", "scenario"])
    band90 = 3 * np.sqrt(0.09 / 300)  # ~3 sigma for ~300 rows per group
    for sc in ("worse", "better", "all"):
        assert abs(cov.loc[("scale_model", sc), "coverage_90"] - 0.9) < band90
        assert abs(cov.loc[("scale_model", sc), "coverage_50"] - 0.5) < 3 * np.sqrt(0.25 / 300)
    assert cov.loc[("constant", "worse"), "coverage_90"] < 0.85
    assert cov.loc[("constant", "better"), "coverage_90"] > 0.95
    assert cov.loc[("scale_model", "worse"), "median_trace_mm2"] > 3 * cov.loc[
        ("scale_model", "better"), "median_trace_mm2"]  # fmt: skip
    with pytest.raises(InputError, match="held-out"):
        calibration.run_study(train, train)


def test_choose_threshold_minimizes_expected_cost():
    p = np.array([0.1, 0.2, 0.5, 0.6, 0.9, 0.95, 0.99, 0.99])
    miss = np.array([True, True, True, False, False, False, False, False])
    # checking the three lowest costs 3; missing any miss costs 10
    assert calibration.choose_threshold(p, miss, cost_miss=10, cost_check=1) == pytest.approx(
        0.5 + 1e-9)  # fmt: skip
    # a miss that cheap is never worth a check
    assert calibration.choose_threshold(p, miss, cost_miss=0.5, cost_check=1) == 0.0


def test_notebook_runs(monkeypatch, tmp_path):
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.delenv("PEPPERJAX_POSTERIOR_DATA", raising=False)
    monkeypatch.chdir(tmp_path)
    os.environ.setdefault("MPLBACKEND", "Agg")
    runpy.run_path(str(ROOT / "notebooks" / "uncertainty.py"), run_name="__main__")


def test_t_regions_cover_t_draws():
    """radius2 of a multivariate t (the marginalized per-fit scale) against draws of scipy's
    multivariate_t; the chi-square radius for dof inf."""
    from pepperjax.posterior._discrepancy import radius2

    S = np.array([[4.0, 1.0, 0.0], [1.0, 9.0, 2.0], [0.0, 2.0, 1.0]])
    x = stats.multivariate_t(loc=np.zeros(3), shape=S, df=3.5).rvs(40000, random_state=0)
    m2 = np.einsum("ni,ij,nj->n", x, np.linalg.inv(S), x)
    for q in (0.5, 0.9):
        assert np.mean(m2 <= radius2(q, 3.5)) == pytest.approx(q, abs=0.01)
    assert radius2(0.9) == pytest.approx(stats.chi2.ppf(0.9, 3))


def _step_rows(n, seed):
    """Residuals whose scale the features explain only in part: log s grows linearly with the
    first feature, and fruits past x0 > 1 (the "worst seen") are 4x wider again - a jump the
    linear scale model cannot follow."""
    rng = np.random.default_rng(seed)
    X = rng.normal(0.0, 1.0, (n, 12))  # as _synthetic_rows: the draws of before, then the rest
    log_s = 1.0 + 0.5 * X[:, :1] + np.where(X[:, :1] > 1.0, np.log(4.0), 0.0)
    r = rng.normal(0.0, 1.0, (n, 3)) * np.sqrt(np.exp(2 * log_s) + 1.0)
    mean = rng.normal(0.0, 50.0, (n, 3))
    X = np.concatenate([X, rng.normal(0.0, 1.0, (n, len(FEATURES) - 12))], axis=1)
    return pd.DataFrame(dict(
        id=[f"f{i}" for i in range(n)], dataset=f"seed{seed}", cpd_method="rigid", status="ok",
        scenario=np.where(X[:, 0] > 1.0, "worst", "rest"), err_mm=np.linalg.norm(r, axis=1),
        residual=list(r), V=[np.eye(3).ravel()] * n, features=list(X), Q=[np.eye(3).ravel()] * n,
        mean=list(mean), truth=list(mean + r), robot=list(mean),
    ))  # fmt: skip


def test_mondrian_groups_cover_the_worst_seen_fruits():
    """One global conformal factor under-covers the worst-seen sixth of held-out fruits; six
    groups on the scale model's own risk score (no label read; the top one is about that
    sixth) bring it to its level, and the fitted term round-trips through its config."""
    from pepperjax.posterior._discrepancy import (
        discrepancy_from_config,
        mahalanobis2_local,
        radius2,
    )

    train, test = _step_rows(720, seed=3), _step_rows(720, seed=4)
    a, t = calibration._arrays(train), calibration._arrays(test)
    names = FEATURES[:2]
    worst = (test["scenario"] == "worst").to_numpy()

    def coverage(term):
        x = t["X"][:, :2]
        m2 = mahalanobis2_local(t["r"], t["V"], np.asarray(term.bias_mm), np.exp(term.log_std(x)))
        inside = m2 <= np.array([radius2(0.9, d) for d in np.broadcast_to(term.dof_of(x), len(x))])
        return inside[worst].mean(), inside.mean()

    one = fit_scale_model(a["r"], a["V"], a["X"][:, :2], names, n_groups=1)
    six = fit_scale_model(a["r"], a["V"], a["X"][:, :2], names, n_groups=6)
    band = 3 * np.sqrt(0.09 / worst.sum())
    assert coverage(one)[0] < 0.9 - band  # the global step misses the jump
    w6, all6 = coverage(six)
    assert abs(w6 - 0.9) < band and abs(all6 - 0.9) < 3 * np.sqrt(0.09 / 720)
    assert len(six.group_edges) == 5 and six.group_k[5] > six.group_k[4]  # the jump
    back = discrepancy_from_config(six.to_config())
    x = t["X"][:, :2]
    np.testing.assert_allclose(back.log_std(x), six.log_std(x))
    np.testing.assert_array_equal(back.dof_of(x), six.dof_of(x))
    with pytest.raises(InputError, match="group_k"):
        ScaleModel(names, (0, 0, 0), (1, 1, 1), (0, 0), (0, 0), (1, 1), group_edges=(0.0,))


def test_miss_model_ranks_and_its_rule_minimizes_cost():
    """A miss that depends on a feature's square (both ends are bad): the logistic model with
    quadratic terms ranks held-out misses near the oracle; its threshold is the expected-cost
    choice; the rule round-trips through PosteriorSettings and decides needs_touch_check."""
    from sklearn.metrics import roc_auc_score

    from pepperjax.posterior import MissModel, PosteriorSettings, fit_miss_model, needs_touch_check
    from pepperjax.posterior._miss import choose_miss_threshold

    rng = np.random.default_rng(7)
    X = rng.normal(0.0, 1.0, (4000, 2))
    logit = -2.0 + 1.5 * X[:, 0] ** 2 + 0.5 * X[:, 1]
    y = rng.random(4000) < 1.0 / (1.0 + np.exp(-logit))
    model = fit_miss_model(X[:2000], y[:2000], ("a", "b"), c=1.0)
    auc = roc_auc_score(y[2000:], model.p_miss(X[2000:]))
    oracle = roc_auc_score(y[2000:], logit[2000:])
    assert auc > oracle - 0.02 and auc > 0.75
    p = np.array([0.05, 0.1, 0.3, 0.6, 0.8, 0.9])
    miss = np.array([False, False, False, True, False, True])
    assert choose_miss_threshold(p, miss, cost_miss=10, cost_check=1) == pytest.approx(0.3)
    assert choose_miss_threshold(p, miss, cost_miss=0.5, cost_check=1) == 1.0  # never check
    rule = MissModel(("visible_fraction", "extent"), (0.7, 0.8), (0.2, 0.2), -1.0,
                     (-2.0, 0.0, 0.0, 0.0, 0.0), threshold=0.5)  # fmt: skip
    s = PosteriorSettings.from_config({"touch_rule": {"rigid": rule.to_config()}, "rig": "ideal"})
    assert s.rule_for("rigid") == rule and s.rule_for("affine") is None and s.rig == "ideal"

    cone = TruncatedCone(16.0, 21.0, 85.0)
    pts, m = cone.grid(16)
    pts = np.asarray(pts, float)[np.asarray(m)] + np.array([380.0, 0.0, 0.0])
    ref = Transform.similarity(np.eye(3, dtype=np.float32), 1.0, np.array([380.0, 0.0, 0.0]))
    post = stem_posterior(pts, ref, model=cone, options=FAST)
    post = post._replace(p_capture=1.0, diagnostics=post.diagnostics._replace(status="ok"))
    vis = np.array(FEATURES) == "visible_fraction"
    seen = post._replace(features=np.where(vis, 0.95, 0.8))
    hidden = post._replace(features=np.where(vis, 0.3, 0.8))
    assert not needs_touch_check(seen, 0.9, rule) and needs_touch_check(hidden, 0.9, rule)
    assert not needs_touch_check(hidden, 0.9)  # P(capture) = 1 without the rule
    # a grouped term on one fruit: its group's factor and tails
    grouped = ScaleModel(("visible_fraction", "extent"), (0, 0, 0), (1, 1, 1), (-1.0, 0.0),
                         (0.7, 0.8), (0.2, 0.2), group_edges=(0.0,), group_k=(1.0, 3.0),
                         group_dof=(5.0, 3.0))  # fmt: skip
    gp = stem_posterior(pts, ref, model=cone, options=FAST, discrepancy=grouped)
    x = gp.features[[FEATURES.index("visible_fraction"), FEATURES.index("extent")]]
    g = int(grouped.group(x))
    assert gp.dof == (5.0, 3.0)[g]
    np.testing.assert_allclose(gp.discrepancy_std, grouped.terms(x)[1])


def test_touch_curves_span_the_tradeoff():
    train, test = _step_rows(200, seed=5), _step_rows(200, seed=6)
    res = calibration.run_study(train, test, features=FEATURES[:2], touch_rule="miss_model")
    cu = res.curves
    assert set(cu["score"]) == {"P(capture) of the posterior", "P(miss) model"}
    for _, g in cu.groupby("score"):
        g = g.sort_values("threshold")
        assert g["sent"].iloc[0] == 1.0 and g["caught"].iloc[0] == 1.0
        assert g["sent"].iloc[-1] == 0.0
        assert np.all(np.diff(g["sent"].to_numpy()) <= 0)
    t = res.touch.set_index(["kind", "scenario"]).loc[("scale_model", "all")]
    assert t["rule"] == "P(miss) model" and 0.0 < t["sent_to_check"] < 1.0


def test_mixture_regions_cover_mixture_draws():
    """radius2 of the two-scale mixture against its own draws (numpy's normal and uniform, not
    our sampler), and scale_factors gives draws of unit covariance and the same law."""
    from pepperjax.posterior._discrepancy import Tails, radius2, scale_factors

    rng = np.random.default_rng(11)
    n, w, rho = 200_000, 0.3, 8.0
    lam = np.where(rng.random(n) < w, rho**2, 1.0)
    m2 = np.sum(rng.standard_normal((n, 3)) ** 2, axis=1) * lam
    for q in (0.5, 0.9, 0.95):
        assert np.mean(m2 <= radius2(q, np.inf, w, rho)) == pytest.approx(q, abs=0.005)
    assert radius2(0.9, np.inf, w, 1.0) == pytest.approx(stats.chi2.ppf(0.9, 3))
    f = scale_factors(rng, n, Tails(np.inf, w, rho))
    z = rng.standard_normal((n, 3)) * f[:, None]
    np.testing.assert_allclose(np.var(z, axis=0), 1.0, atol=0.02)
    inflate = float(Tails(np.inf, w, rho).inflation())
    assert np.mean(np.sum(z**2, 1) * inflate <= radius2(0.5, np.inf, w, rho)) == pytest.approx(
        0.5, abs=0.005
    )


def _gross_rows(n, seed):
    """A ~5 mm core plus gross misses 7x wider, more of them where the first feature is high
    (the registration's two regimes: a fit of the fruit, or the wrong object)."""
    rng = np.random.default_rng(seed)
    X = rng.normal(0.0, 1.0, (n, 2))
    s = np.exp(1.5 + 0.3 * X[:, :1]) * np.ones((1, 3))
    w = 0.5 / (1.0 + np.exp(-(X[:, 0] - 0.5)))
    lam = np.where(rng.random(n) < w, 49.0, 1.0)
    return rng.standard_normal((n, 3)) * s * np.sqrt(lam)[:, None], X


def test_mixture_holds_both_quantiles_where_a_t_cannot():
    """Held-out synthetic fruits of a core + gross-miss law: the grouped t, its tails chosen for
    the 50 % region, misses it or the 90 % one; the two-scale mixture holds both (binomial
    bands), round-trips through its config, and bad mixture fields are rejected."""
    from pepperjax.posterior._discrepancy import (
        discrepancy_from_config,
        mahalanobis2_local,
        radius2,
    )

    r, X = _gross_rows(600, seed=21)
    rt, Xt = _gross_rows(1500, seed=22)
    V = np.tile(0.05 * np.eye(3), (600, 1, 1))

    def coverage(term, q):
        m2 = mahalanobis2_local(rt, V[:1].repeat(len(rt), 0), np.asarray(term.bias_mm),
                                np.exp(term.log_std(Xt)))  # fmt: skip
        r2 = np.array([radius2(q, *law) for law in zip(*term.tails_of(Xt), strict=True)])
        return np.mean(m2 <= r2)

    t = fit_scale_model(r, V, X, ("a", "b"), n_groups=3, tails="t")
    mix = fit_scale_model(r, V, X, ("a", "b"), n_groups=3, tails="mixture")
    band50, band90 = 3 * np.sqrt(0.25 / 1500), 3 * np.sqrt(0.09 / 1500)
    assert abs(coverage(t, 0.5) - 0.5) > 0.08 or abs(coverage(t, 0.9) - 0.9) > 0.04
    assert abs(coverage(mix, 0.5) - 0.5) < band50 + 0.03
    assert abs(coverage(mix, 0.9) - 0.9) < band90 + 0.02
    assert mix.tails == "mixture" and all(0 < w < 1 for w in mix.group_weight)
    assert mix.group_weight[2] > mix.group_weight[0]  # more gross misses where they are
    back = discrepancy_from_config(mix.to_config())
    assert back == mix
    with pytest.raises(InputError, match="group_weight"):
        ScaleModel(("a",), (0, 0, 0), (1, 1, 1), (0.0,), (0.0,), (1.0,), group_edges=(0.0,),
                   group_k=(1.0, 2.0), group_dof=(np.inf, np.inf), tails="mixture",
                   group_weight=(0.1,), group_ratio=(3.0, 4.0))  # fmt: skip
    with pytest.raises(InputError, match="tails"):
        ScaleModel(("a",), (0, 0, 0), (1, 1, 1), (0.0,), (0.0,), (1.0,), tails="cauchy")


def test_mixture_term_on_a_real_posterior():
    """A mixture term on one fruit: covariance = (1 - w + w rho^2) x the core scale, the 90 %
    ellipsoid's radius is the mixture's, P(capture) agrees with draws of the law, and the
    Laplace and Gaussian paths agree when w = 0."""
    from pepperjax.posterior._discrepancy import radius2

    cone = TruncatedCone(16.0, 21.0, 85.0)
    pts, m = cone.grid(16)
    pts = np.asarray(pts, float)[np.asarray(m)] + np.array([380.0, 0.0, 0.0])
    ref = Transform.similarity(np.eye(3, dtype=np.float32), 1.0, np.array([380.0, 0.0, 0.0]))
    kw = dict(features=("visible_fraction",), bias_mm=(0, 0, 0), log_std0=(1.5, 1.5, 1.5),
              weights=(0.0,), x_mean=(0.5,), x_scale=(1.0,))  # fmt: skip
    mix = ScaleModel(**kw, tails="mixture", gross_weight=0.25, gross_ratio=6.0)
    gauss = ScaleModel(**kw)
    pm = stem_posterior(pts, ref, model=cone, options=FAST, discrepancy=mix)
    pg = stem_posterior(pts, ref, model=cone, options=FAST, discrepancy=gauss)
    assert (pm.gross_weight, pm.gross_ratio) == (0.25, 6.0)
    np.testing.assert_allclose(pm.cov, (0.75 + 0.25 * 36.0) * pg.cov, rtol=1e-7, atol=1e-5)
    e = pm.ellipsoid(0.9)
    assert e.radius2 == pytest.approx(radius2(0.9, np.inf, 0.25, 6.0))
    np.testing.assert_allclose(e.cov, pg.cov, rtol=1e-7, atol=1e-5)  # core scale = Gaussian
    rng = np.random.default_rng(5)
    L = np.linalg.cholesky(pg.cov)
    lam = np.where(rng.random(40000) < 0.25, 6.0, 1.0)
    d = pm.mean + (rng.standard_normal((40000, 3)) * lam[:, None]) @ L.T
    p = np.mean(np.linalg.norm(d - pm.point_estimate, axis=1) <= pm.capture_radius)
    assert pm.p_capture == pytest.approx(p, abs=0.015) and pm.p_capture < pg.p_capture


def test_flatness_tells_a_fruit_front_from_a_leaf():
    """``sag`` / ``plane_rms``: a half cylinder of radius 20 mm bulges by about its radius; a
    plane (a leaf) not at all."""
    from pepperjax.posterior._evidence import _flatness

    rng = np.random.default_rng(0)
    z = rng.uniform(0.0, 80.0, 2000)
    phi = rng.uniform(-np.pi / 2, np.pi / 2, 2000)
    front = np.stack([-20.0 * np.cos(phi), 20.0 * np.sin(phi), z], axis=1)
    leaf = np.stack([0.3 * rng.standard_normal(2000), 40.0 * np.sin(phi), z], axis=1)
    sag_f, rms_f = _flatness(front)
    sag_l, rms_l = _flatness(leaf)
    assert 10.0 < sag_f < 30.0 and rms_f > 4.0, (sag_f, rms_f)
    assert sag_l < 1.0 and rms_l < 0.5, (sag_l, rms_l)


def test_caught_threshold_sends_the_fewest_that_catch_the_share():
    from pepperjax.posterior._miss import caught_threshold

    p = np.array([0.9, 0.8, 0.7, 0.6, 0.5, 0.1])
    miss = np.array([1, 1, 1, 0, 1, 0], bool)
    t = caught_threshold(p, miss, 0.75)
    assert (p[miss] > t).mean() == 0.75 and (p > t).mean() == 0.5
    assert (p[miss] > caught_threshold(p, miss, 1.0)).all()
    with pytest.raises(InputError, match="caught"):
        caught_threshold(p, miss, 0.0)


def test_cross_validation_prefers_the_informative_features():
    """Leave-one-dataset-out over three seeds: the touch rule on the feature that drives the
    error ranks the misses better than one on noise, and every out-of-fold row is counted once."""
    train = pd.concat([_step_rows(80, seed=s) for s in (7, 8, 9)], ignore_index=True)
    cv = calibration.cross_validate(
        train,
        {"x0": {"miss_features": FEATURES[:1]}, "noise": {"miss_features": FEATURES[5:6]}},
        features=FEATURES[:1],
        touch_rule="miss_model",
        miss_caught=0.9,
    )
    a = cv[cv["scenario"] == "all"].set_index("candidate")
    assert (a["n"] == 240).all()
    assert a.loc["x0", "least_sent_fold_mean"] < a.loc["noise", "least_sent_fold_mean"] - 0.1
    assert 0.8 < a.loc["x0", "coverage_90"] < 1.0 and a.loc["x0", "misses_caught"] > 0.75
    assert set(cv["scenario"]) == {"all", "worst", "rest"}
    with pytest.raises(InputError, match="three"):
        calibration.cross_validate(train[train["dataset"] != "seed9"], {"x0": {}})
    with pytest.raises(InputError, match="featurez"):  # a candidate's setting must be run_study's
        calibration.cross_validate(train, {"typo": {"featurez": FEATURES[:1]}})
