"""The calibration study: does the stem posterior's 90 % region hold the truth 90 % of the time?

Simulated fruits with known cutting points (:mod:`pepperjax.sim.scenes`) go through the pipeline
(:func:`pepperjax.pipeline.estimate_batch`, rigid and affine CPD); each fitted estimate gets a
model posterior (:func:`pepperjax.posterior.stem_posterior`, no discrepancy term) whose moments,
local frame and evidence features go into one table (:func:`posterior_table`, one row per fruit,
CPD method and inference method). The study then:

1. fits, on the *training* rows and per CPD method, a constant :class:`Discrepancy` (the old
   term, as a baseline) and a :class:`ScaleModel` (:func:`fit_terms`);
2. chooses the touch-check rule on the training rows by an expected-cost rule: a threshold on
   P(capture) (:func:`choose_threshold`), or (shipped) a logistic model of the miss on the
   evidence features with its threshold chosen on out-of-fold predictions (:func:`fit_rules`,
   :class:`~pepperjax.posterior.MissModel`);
3. reports on the *held-out* rows (scenes of other seeds) the coverage of the 50 / 90 % regions
   per CPD method and per scenario / occlusion type, the median trace of the covariance, and
   the touch check's share of fruits sent to a check and of real misses (> capture radius)
   caught (:func:`evaluate`, :func:`touch_table`) and the whole trade-off of each ranking
   (:func:`touch_curves`); :func:`reliability_figure` draws nominal vs empirical coverage per
   method and occlusion type, :func:`touch_tradeoff_figure` the trade-off.

:func:`cross_validate` compares candidate settings (features, touch rule) by leaving one training
dataset out at a time, so that the choice among them is made on training scenes only.

The table holds everything the fits need, so they rerun in seconds from its parquet cache.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
import warnings
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from .._errors import InputError
from ..pipeline import PipelineConfig, PoseEstimate, estimate_batch
from ._discrepancy import (
    Discrepancy,
    ScaleModel,
    Tails,
    fit_scale_model,
    mahalanobis2_local,
    radius2,
)
from ._evidence import FEATURES
from ._figures import reliability_figure, touch_tradeoff_figure
from ._methods import Emcee, Laplace, stem_posterior
from ._miss import MissModel, caught_threshold, choose_miss_threshold, fit_miss_model
from ._model import ModelOptions, StemPrior

__all__ = [
    "Case",
    "StudyResult",
    "choose_threshold",
    "collect_cases",
    "coverage_table",
    "cross_validate",
    "evaluate",
    "fit_rules",
    "fit_terms",
    "markdown",
    "posterior_table",
    "reliability_figure",
    "run_study",
    "touch_curves",
    "touch_table",
    "touch_tradeoff_figure",
    "with_checks",
]

LEVELS_CURVE = tuple(float(q) for q in np.round(np.arange(0.05, 1.0, 0.05), 2))


@dataclasses.dataclass
class Case:
    """One fitted fruit of one CPD method, with its truth (frame M, mm)."""

    id: str
    dataset: str
    scenario: str  # "greenhouse I".."greenhouse IV", "angle"
    estimate: PoseEstimate
    truth: np.ndarray


def _scenario(measurement: Any) -> str:
    md = dict(measurement.metadata or {})
    if "platform" in md:
        return "angle"
    return f"greenhouse {md.get('occlusion', '?')}"


def collect_cases(
    measurements: Iterable[Any],
    cfg: PipelineConfig,
    *,
    dataset: str,
    methods: Sequence[str] = ("rigid", "affine"),
) -> list[Case]:
    """Run the pipeline (every method) on measurements with truth; keep the fitted estimates."""
    ms = [m for m in measurements if m.truth is not None]
    by_id = {str(m.id): m for m in ms}
    out = []
    for est in estimate_batch(ms, cfg, methods=list(methods)):
        if not est.fitted or est.points is None or len(est.points) < 30:
            continue
        m = by_id[est.measurement_id]
        out.append(
            Case(
                est.measurement_id,
                dataset,
                _scenario(m),
                est,
                np.asarray(m.truth.cutting_point_mm, float),
            )
        )
    return out


def posterior_table(
    cases: Sequence[Case],
    *,
    method: Laplace | Emcee = Laplace(),
    options: ModelOptions = ModelOptions(),
    prior: StemPrior = StemPrior(),
    model: Any = None,
    progress: Any = None,
) -> pd.DataFrame:
    """One row per case: the model posterior (no discrepancy term) and its evidence features.

    Columns: ``id, dataset, scenario, cpd_method, posterior, status, seconds, err_mm`` (the robot's
    error), ``mean, truth, robot`` (3 values, M), ``Q`` (9, the local frame, row-major),
    ``V`` (9, the model covariance in the local frame), ``residual`` (3, ``Q^T (truth - mean)``),
    ``features`` (:data:`~pepperjax.posterior.FEATURES`). A case whose posterior fails is left
    out (with a warning), never stopping the study.
    """
    from ._decision import context_of, reference_of

    rows = []
    name = "laplace" if isinstance(method, Laplace) else "emcee"
    it = cases if progress is None else progress(cases)
    for i, c in enumerate(it):
        est = c.estimate
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                post = stem_posterior(
                    est.points,
                    reference_of(est),
                    method=method,
                    model=model,
                    prior=prior,
                    options=options,
                    context=context_of(est),
                    point_estimate=est.cutting_point,
                    seed=i,
                )
        except (InputError, np.linalg.LinAlgError, FloatingPointError) as exc:
            warnings.warn(f"posterior of {c.id} ({est.method}) failed: {exc}", stacklevel=2)
            continue
        Q = post.local
        rows.append(
            dict(
                id=c.id,
                dataset=c.dataset,
                scenario=c.scenario,
                cpd_method=est.method,
                posterior=name,
                status=post.diagnostics.status,
                seconds=post.diagnostics.seconds,
                err_mm=float(np.linalg.norm(c.truth - post.point_estimate)),
                mean=post.model_mean.tolist(),
                truth=c.truth.tolist(),
                robot=post.point_estimate.tolist(),
                Q=Q.ravel().tolist(),
                V=(Q.T @ post.model_cov @ Q).ravel().tolist(),
                residual=(Q.T @ (c.truth - post.model_mean)).tolist(),
                features=post.features.tolist(),
            )
        )
    return pd.DataFrame(rows)


def _arrays(df: pd.DataFrame) -> dict[str, np.ndarray]:
    n = len(df)
    return dict(
        r=np.stack(df["residual"].map(np.asarray).to_numpy()).reshape(n, 3),
        V=np.stack(df["V"].map(np.asarray).to_numpy()).reshape(n, 3, 3),
        X=np.stack(df["features"].map(np.asarray).to_numpy()).reshape(n, -1),
        Q=np.stack(df["Q"].map(np.asarray).to_numpy()).reshape(n, 3, 3),
        mean=np.stack(df["mean"].map(np.asarray).to_numpy()).reshape(n, 3),
        robot=np.stack(df["robot"].map(np.asarray).to_numpy()).reshape(n, 3),
        truth=np.stack(df["truth"].map(np.asarray).to_numpy()).reshape(n, 3),
    )


def constant_term(df: pd.DataFrame, level: float = 0.9) -> Discrepancy:
    """The constant term of old: bias = mean residual, per-axis variance about it scaled by a
    factor ``k`` that makes the training coverage at ``level`` exact."""
    a = _arrays(df)
    bias = a["r"].mean(axis=0)
    sd = np.sqrt(np.maximum(((a["r"] - bias) ** 2).mean(axis=0), 1e-6))
    r2 = stats.chi2.ppf(level, 3)
    lo, hi = 0.0, 1.0

    def cover(k):
        return np.mean(
            mahalanobis2_local(a["r"], a["V"], bias, np.tile(k * sd, (len(df), 1))) <= r2
        )

    while cover(hi) < level and hi < 64:
        hi *= 2
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if cover(mid) < level else (lo, mid)
    return Discrepancy(tuple(bias), tuple(hi * sd))


def fit_terms(
    train: pd.DataFrame,
    *,
    features: Sequence[str] = FEATURES,
    ridge: float = 1.0,
    level: float = 0.9,
    n_groups: int = 1,
    tails: str = "t",
) -> dict[str, dict[str, Discrepancy | ScaleModel]]:
    """Per CPD method: ``{"constant": Discrepancy, "scale_model": ScaleModel}`` fitted on the
    training rows (``n_groups``: the scale model's Mondrian groups, ``tails``: ``"t"`` or
    ``"mixture"``, :func:`fit_scale_model`)."""
    idx = [FEATURES.index(f) for f in features]
    out = {}
    for cpd_method, g in train.groupby("cpd_method"):
        a = _arrays(g)
        out[str(cpd_method)] = {
            "constant": constant_term(g, level),
            "scale_model": fit_scale_model(
                a["r"],
                a["V"],
                a["X"][:, idx],
                tuple(features),
                ridge=ridge,
                level=level,
                n_groups=n_groups,
                tails=tails,
            ),
        }
    return out


def apply_term(
    df: pd.DataFrame, term: Discrepancy | ScaleModel, *, radius: float = 15.0
) -> pd.DataFrame:
    """Per row: ``m2`` (squared Mahalanobis distance of the truth in the scale matrix), ``dof``,
    ``gross_weight``, ``gross_ratio`` (the tails, :class:`~pepperjax.posterior._discrepancy.Tails`),
    ``group`` (the term's Mondrian group), ``trace`` (of the covariance, mm^2) and
    ``p_capture`` under the model posterior plus ``term`` (as
    :func:`pepperjax.posterior.stem_posterior` builds them)."""
    a = _arrays(df)
    n = len(df)
    if isinstance(term, ScaleModel):
        x = a["X"][:, [FEATURES.index(f) for f in term.features]]
        std = np.exp(term.log_std(x))
        tails = Tails(*(np.asarray(v, float).reshape(n) for v in term.tails_of(x)))
        group = np.asarray(term.group(x)).reshape(n)
    else:
        std = np.tile(np.asarray(term.std_mm), (n, 1))
        tails, group = Tails(np.full(n, math.inf), np.zeros(n), np.ones(n)), np.zeros(n, int)
    dof = tails.dof
    bias = np.asarray(term.bias_mm)
    m2 = mahalanobis2_local(a["r"], a["V"], bias, std)
    S_local = a["V"] + np.einsum("na,ab->nab", std**2, np.eye(3))
    S = np.einsum("nij,njk,nlk->nil", a["Q"], S_local, a["Q"])
    mean = a["mean"] + np.einsum("nij,j->ni", a["Q"], bias)
    finite = np.isfinite(dof)
    inflate = tails.inflation()
    rng = np.random.default_rng(0)
    z = rng.standard_normal((4000, 3))
    chi = {float(d): np.sqrt(d / rng.chisquare(d, 4000)) for d in np.unique(dof[finite])}
    u = rng.random(4000)  # the mixture's component of each draw (u < w: gross miss)
    p = np.empty(n)
    for i in range(n):
        L = np.linalg.cholesky(0.5 * (S[i] + S[i].T) + 1e-9 * np.eye(3))
        zi = z * chi[float(dof[i])][:, None] if finite[i] else z  # t draws of scale S
        if tails.gross_weight[i] > 0:  # mixture draws of core scale S
            zi = zi * np.where(u < tails.gross_weight[i], tails.gross_ratio[i], 1.0)[:, None]
        draws = mean[i] + zi @ L.T
        p[i] = np.mean(np.linalg.norm(draws - a["robot"][i], axis=1) <= radius)
    return pd.DataFrame(
        {
            "m2": m2,
            "dof": dof,
            "gross_weight": tails.gross_weight,
            "gross_ratio": tails.gross_ratio,
            "group": group,
            "trace": inflate * np.trace(S, axis1=1, axis2=2),
            "p_capture": p,
        },
        index=df.index,
    )


def evaluate(
    df: pd.DataFrame,
    terms: Mapping[str, Discrepancy | ScaleModel],
    *,
    levels: Sequence[float] = LEVELS_CURVE,
    radius: float = 15.0,
) -> pd.DataFrame:
    """``df`` with ``m2, trace, p_capture`` and ``cov_<level>`` (inside the region) columns,
    each row under its CPD method's term."""
    parts = []
    for cpd_method, g in df.groupby("cpd_method"):
        if str(cpd_method) not in terms:
            continue
        parts.append(pd.concat([g, apply_term(g, terms[str(cpd_method)], radius=radius)], axis=1))
    out = pd.concat(parts) if parts else df.iloc[:0]
    for q in levels:
        laws = zip(out["dof"], out["gross_weight"], out["gross_ratio"], strict=True)
        r2 = np.array([radius2(q, *t) for t in laws]) if len(out) else np.zeros(0)
        out[f"cov_{q:.2f}"] = out["m2"].to_numpy() <= r2
    return out


def coverage_table(ev: pd.DataFrame, by: Sequence[str] = ("cpd_method",)) -> pd.DataFrame:
    """Coverage of the 50 / 90 % regions, median trace and counts per group."""
    g = ev.groupby(list(by))
    return pd.DataFrame(
        {
            "n": g.size(),
            "coverage_50": g["cov_0.50"].mean(),
            "coverage_90": g["cov_0.90"].mean(),
            "median_trace_mm2": g["trace"].median(),
            "median_err_mm": g["err_mm"].median(),
        }
    ).reset_index()


def choose_threshold(
    p_capture: np.ndarray,
    miss: np.ndarray,
    *,
    cost_miss: float = 10.0,
    cost_check: float = 1.0,
) -> float:
    """The P(capture) threshold (check when ``P < threshold``) of least expected cost on
    training fruits: ``cost_miss`` for each miss sent to the cutter unchecked, ``cost_check``
    for each touch check (a needless one or one that catches a miss; a caught miss costs the
    check only). Ties go to the lower threshold (fewer checks)."""
    p = np.asarray(p_capture, float)
    m = np.asarray(miss, bool)
    cands = np.unique(np.concatenate([[0.0], p + 1e-9, [1.0 + 1e-9]]))
    cost = [cost_miss * np.sum(m & (p >= t)) + cost_check * np.sum(p < t) for t in cands]
    return float(min(cands[int(np.argmin(cost))], 1.0))


def _miss_of(df: pd.DataFrame, radius: float) -> np.ndarray:
    return (df["err_mm"] > radius).to_numpy(bool)


def _feature_matrix(df: pd.DataFrame, names: Sequence[str]) -> np.ndarray:
    return _arrays(df)["X"][:, [FEATURES.index(f) for f in names]]


def fit_rules(
    train: pd.DataFrame,
    *,
    features: Sequence[str],
    c: float = 0.3,
    cost_miss: float = 10.0,
    cost_check: float = 1.0,
    radius: float = 15.0,
    caught: float | None = None,
) -> dict[str, MissModel]:
    """Per CPD method: a :class:`MissModel` fitted on the training rows whose inference is ok
    (the rest are checked anyway), its threshold the least expected cost on *out-of-fold*
    predictions (folds: the training datasets, or 5 interleaved folds from one dataset), so
    that the threshold does not ride on the fit's own optimism; with ``caught`` instead the
    fewest checks that catch that share of the out-of-fold misses (:func:`caught_threshold`)."""
    out = {}
    for cpd_method, g in train[train["status"] == "ok"].groupby("cpd_method"):
        X, y = _feature_matrix(g, features), _miss_of(g, radius)
        datasets = g["dataset"].to_numpy()
        folds = datasets if len(set(datasets)) > 1 else np.arange(len(g)) % 5
        oof = np.full(len(g), np.nan)
        for f in np.unique(folds):
            hold = folds == f
            if y[~hold].all() or not y[~hold].any():
                continue
            oof[hold] = fit_miss_model(X[~hold], y[~hold], features, c=c).p_miss(X[hold])
        ok = np.isfinite(oof)
        if caught is None:
            th = choose_miss_threshold(oof[ok], y[ok], cost_miss=cost_miss, cost_check=cost_check)
        else:
            th = caught_threshold(oof[ok], y[ok], caught)
        out[str(cpd_method)] = fit_miss_model(X, y, features, c=c, threshold=th, radius_mm=radius)
    return out


def with_checks(
    ev: pd.DataFrame,
    thresholds: Mapping[str, float],
    rules: Mapping[str, MissModel] | None = None,
) -> pd.DataFrame:
    """``ev`` with ``p_miss`` (NaN without a rule) and ``check``: as
    :func:`~pepperjax.posterior.needs_touch_check`, the inference not ok, else the CPD method's
    rule (``P(miss) > threshold``) if it has one, else ``P(capture) < threshold``."""
    rules = dict(rules or {})
    p_miss = np.full(len(ev), np.nan)
    check = np.zeros(len(ev), bool)
    pos = {k: i for i, k in enumerate(ev.index)}
    for m, g in ev.groupby("cpd_method"):
        idx = [pos[k] for k in g.index]
        if str(m) in rules:
            r = rules[str(m)]
            p_miss[idx] = r.p_miss(_feature_matrix(g, r.features))
            check[idx] = p_miss[idx] > r.threshold
        else:
            check[idx] = g["p_capture"].to_numpy(float) < thresholds[str(m)]
    check |= (ev["status"] != "ok").to_numpy()
    return ev.assign(p_miss=p_miss, check=check)


def touch_table(
    ev: pd.DataFrame,
    thresholds: Mapping[str, float],
    *,
    radius: float = 15.0,
    by: Sequence[str] = ("cpd_method",),
    rules: Mapping[str, MissModel] | None = None,
) -> pd.DataFrame:
    """Share of fruits sent to a check and share of real misses (error > ``radius``) caught
    (the check as :func:`with_checks`)."""
    ev = with_checks(ev, thresholds, rules).assign(miss=lambda d: d["err_mm"] > radius)
    rules = dict(rules or {})
    rows = []
    for key, g in ev.groupby(list(by)):
        key = key if isinstance(key, tuple) else (key,)
        miss = g["miss"].to_numpy()
        m = g["cpd_method"].iloc[0]
        rows.append(
            dict(zip(by, key, strict=True))
            | dict(
                n=len(g),
                rule="P(miss) model" if m in rules else "P(capture)",
                threshold=rules[m].threshold if m in rules else thresholds[m],
                sent_to_check=float(g["check"].mean()),
                n_misses=int(miss.sum()),
                misses_caught=float(g["check"][miss].mean()) if miss.any() else float("nan"),
            )
        )
    return pd.DataFrame(rows)


def touch_curves(
    ev: pd.DataFrame, rules: Mapping[str, MissModel] | None = None, *, radius: float = 15.0
) -> pd.DataFrame:
    """The trade-off of each ranking score per CPD method: ``cpd_method, score, threshold,
    sent, caught`` over every threshold (fruits whose inference is not ok are always sent);
    scores: ``1 - P(capture)`` of the posterior and, with ``rules``, ``P(miss)``."""
    ev = with_checks(ev, {m: 0.5 for m in ev["cpd_method"].unique()}, rules)
    rows = []
    for m, g in ev.groupby("cpd_method"):
        miss = _miss_of(g, radius)
        forced = (g["status"] != "ok").to_numpy()
        scores = {"P(capture) of the posterior": 1.0 - g["p_capture"].to_numpy(float)}
        if np.isfinite(g["p_miss"]).all():
            scores["P(miss) model"] = g["p_miss"].to_numpy(float)
        for name, sc in scores.items():
            for t, sent, caught in _sweep(sc, forced, miss):
                rows.append(dict(cpd_method=m, score=name, threshold=t, sent=sent, caught=caught))
    return pd.DataFrame(rows)


def _sweep(
    score: np.ndarray, forced: np.ndarray, miss: np.ndarray
) -> list[tuple[float, float, float]]:
    """``(threshold, sent, caught)`` of a check when ``score >= threshold`` (the ``forced``
    always), over every threshold: the score's values and ``inf``."""
    out = []
    for t in np.unique(np.concatenate([score, [np.inf]])):
        sent = forced | (score >= t)
        caught = float(sent[miss].mean()) if miss.any() else float("nan")
        out.append((float(t), float(sent.mean()), caught))
    return out


@dataclasses.dataclass
class StudyResult:
    """What :func:`run_study` found: the fitted terms and rules, and the held-out report."""

    terms: dict[str, dict[str, Discrepancy | ScaleModel]]  # cpd method -> kind -> term
    thresholds: dict[str, float]  # cpd method -> P(capture) threshold (scale model)
    evaluated: dict[str, pd.DataFrame]  # kind -> held-out rows with m2, trace, p_capture, cov_*
    coverage: pd.DataFrame  # kind, cpd_method, scenario ("all" too), n, coverage_50/90, ...
    touch: pd.DataFrame  # kind, cpd_method, scenario, n, rule, threshold, sent_to_check, ...
    rules: dict[str, MissModel] = dataclasses.field(default_factory=dict)  # cpd method -> rule
    curves: pd.DataFrame | None = None  # held-out trade-off (touch_curves), scale model


def run_study(
    train: pd.DataFrame,
    test: pd.DataFrame,
    *,
    features: Sequence[str] = FEATURES,
    ridge: float = 1.0,
    level: float = 0.9,
    cost_miss: float = 10.0,
    cost_check: float = 1.0,
    radius: float = 15.0,
    n_groups: int = 1,
    touch_rule: str = "p_capture",
    miss_features: Sequence[str] | None = None,
    miss_c: float = 0.3,
    tails: str = "t",
    miss_caught: float | None = None,
) -> StudyResult:
    """Fit on ``train`` (per CPD method), choose the touch-check rule on ``train``, and report on
    ``test`` (rows of :func:`posterior_table`; their ``dataset`` values must differ).

    ``n_groups``, ``tails``: the scale model's Mondrian groups and tails
    (:func:`fit_scale_model`); ``touch_rule``:
    ``"p_capture"`` (a threshold on P(capture), :func:`choose_threshold`) or ``"miss_model"``
    (:func:`fit_rules` on ``miss_features``, default ``features``, inverse penalty ``miss_c``);
    both with the costs ``cost_miss`` (an unchecked miss) and ``cost_check`` (a check), or for
    the P(miss) rule with ``miss_caught`` the threshold that catches that share of the
    out-of-fold training misses."""
    if not len(train) or not len(test):
        raise InputError("train/test", (len(train), len(test)), "both splits need fruits")
    shared = set(train["dataset"]) & set(test["dataset"])
    if shared:
        raise InputError("test", sorted(shared), "held-out datasets must not be fitted on")
    if touch_rule not in ("p_capture", "miss_model"):
        raise InputError("touch_rule", touch_rule, "must be 'p_capture' or 'miss_model'")
    terms = fit_terms(
        train, features=features, ridge=ridge, level=level, n_groups=n_groups, tails=tails
    )
    rules = _touch_rules(train, touch_rule, tuple(miss_features or features), miss_c,
                         cost_miss, cost_check, radius, miss_caught)  # fmt: skip
    thresholds: dict[str, float] = {}
    evaluated, cov_parts, touch_parts = {}, [], []
    for kind in ("constant", "scale_model"):
        chosen = {m: t[kind] for m, t in terms.items()}
        th = _thresholds(evaluate(train, chosen, radius=radius), radius, cost_miss, cost_check)
        kind_rules = rules if kind == "scale_model" else {}
        if kind == "scale_model":
            thresholds = th
        ev = evaluate(test, chosen, radius=radius)
        evaluated[kind] = with_checks(ev, th, kind_rules)
        for by in (("cpd_method",), ("cpd_method", "scenario")):
            c = coverage_table(ev, by)
            t = touch_table(ev, th, radius=radius, by=by, rules=kind_rules)
            if len(by) == 1:
                c["scenario"], t["scenario"] = "all", "all"
            cov_parts.append(c.assign(kind=kind))
            touch_parts.append(t.assign(kind=kind))
    cols = ["kind", "cpd_method", "scenario"]
    coverage = pd.concat(cov_parts, ignore_index=True)
    touch = pd.concat(touch_parts, ignore_index=True)
    coverage = coverage[cols + [c for c in coverage.columns if c not in cols]]
    touch = touch[cols + [c for c in touch.columns if c not in cols]]
    return StudyResult(
        terms,
        thresholds,
        evaluated,
        coverage.sort_values(cols, ignore_index=True),
        touch.sort_values(cols, ignore_index=True),
        rules,
        touch_curves(evaluated["scale_model"], rules, radius=radius),
    )


def _least_sent(ev: pd.DataFrame, radius: float, share: float) -> float:
    """The fewest fruits sent (share) by any threshold on the touch rule's score (``P(miss)``,
    else ``1 - P(capture)``) that catches ``share`` of the misses; the not-ok ones are sent."""
    miss = _miss_of(ev, radius)
    if not miss.any():
        return float("nan")
    p_miss = ev["p_miss"].to_numpy(float)
    sc = p_miss if np.isfinite(p_miss).all() else 1.0 - ev["p_capture"].to_numpy(float)
    forced = (ev["status"] != "ok").to_numpy()
    return min([sent for _, sent, caught in _sweep(sc, forced, miss) if caught >= share] + [1.0])


def _touch_rules(
    train: pd.DataFrame,
    touch_rule: str,
    miss_features: tuple[str, ...],
    miss_c: float,
    cost_miss: float,
    cost_check: float,
    radius: float,
    miss_caught: float | None,
) -> dict[str, MissModel]:
    """The P(miss) rules of ``touch_rule="miss_model"`` (:func:`fit_rules`), else none."""
    if touch_rule != "miss_model":
        return {}
    return fit_rules(train, features=miss_features, c=miss_c, cost_miss=cost_miss,
                     cost_check=cost_check, radius=radius, caught=miss_caught)  # fmt: skip


def _thresholds(
    tr: pd.DataFrame, radius: float, cost_miss: float, cost_check: float
) -> dict[str, float]:
    """Per CPD method, the P(capture) threshold of :func:`choose_threshold` on evaluated training
    rows (fitted ones only: the rest are checked anyway)."""
    ok = tr[tr["status"] == "ok"]
    costs = dict(cost_miss=cost_miss, cost_check=cost_check)
    return {
        str(m): choose_threshold(g["p_capture"].to_numpy(float), _miss_of(g, radius), **costs)
        for m, g in ok.groupby("cpd_method")
    }


@functools.cache
def _study_defaults() -> dict[str, Any]:
    """:func:`run_study`'s keyword settings and their defaults."""
    sig = inspect.signature(run_study).parameters.values()
    return {p.name: p.default for p in sig if p.kind is p.KEYWORD_ONLY}


def _fold(train: pd.DataFrame, test: pd.DataFrame, memo: dict, **settings: Any) -> pd.DataFrame:
    """The held-out rows of :func:`run_study`'s scale model (its ``evaluated["scale_model"]``)
    for ``settings`` (its keyword arguments), without the constant term, the tables and the
    curves; ``memo`` keeps the fitted terms of a training split for candidates that differ only
    in the touch rule."""
    defaults = _study_defaults()
    unknown = sorted(set(settings) - set(defaults))
    if unknown:
        why = f"not a setting of run_study ({', '.join(sorted(defaults))})"
        raise InputError(unknown[0], settings[unknown[0]], why)
    s = defaults | settings
    features, radius = tuple(s["features"]), float(s["radius"])
    key = (tuple(sorted(set(train["dataset"]))), features, s["ridge"], s["level"],
           s["n_groups"], s["tails"])  # fmt: skip
    if key not in memo:
        memo[key] = fit_terms(train, features=features, ridge=s["ridge"], level=s["level"],
                              n_groups=s["n_groups"], tails=s["tails"])  # fmt: skip
    chosen = {m: t["scale_model"] for m, t in memo[key].items()}
    rules = _touch_rules(train, s["touch_rule"], tuple(s["miss_features"] or features), s["miss_c"],
                         s["cost_miss"], s["cost_check"], radius, s["miss_caught"])  # fmt: skip
    need = set(chosen) - set(rules)  # methods that a threshold decides
    tr = evaluate(train, chosen, radius=radius) if need else train.iloc[:0]
    th = _thresholds(tr, radius, s["cost_miss"], s["cost_check"])
    return with_checks(evaluate(test, chosen, radius=radius), th, rules)


def cross_validate(
    train: pd.DataFrame,
    candidates: Mapping[str, Mapping[str, Any]],
    *,
    share: float = 0.9,
    **common: Any,
) -> pd.DataFrame:
    """Leave one training dataset out at a time: each candidate's setting of :func:`run_study`
    (keyword arguments ``common`` updated by the candidate's) is fitted on the other datasets
    and evaluated on the one left out, and the out-of-fold rows are pooled.

    Returns one row per candidate, CPD method and scenario (``"all"`` too): ``n``,
    ``coverage_50``, ``coverage_90``, ``median_trace_mm2``, ``sent_to_check``, ``n_misses``,
    ``misses_caught`` (the candidate's touch rule at its own threshold) and, on the ``"all"``
    rows, ``least_sent_fold_mean``: the mean over folds of the fewest fruits sent by any
    threshold that catches ``share`` of the fold's misses (how well the rule ranks).
    """
    datasets = sorted(set(train["dataset"]))
    if len(datasets) < 3:
        raise InputError("train", datasets, "cross-validation needs at least three datasets")
    rows, memo = [], {}
    for name, kw in candidates.items():
        args = dict(common) | dict(kw)
        radius = float(args.get("radius", 15.0))
        parts, least = [], {}
        for d in datasets:
            hold = (train["dataset"] == d).to_numpy()
            ev = _fold(train[~hold], train[hold], memo, **args)
            parts.append(ev)
            for m, g in ev.groupby("cpd_method"):
                least.setdefault(str(m), []).append(_least_sent(g, radius, share))
        ev = pd.concat(parts, ignore_index=True)
        ev["miss"] = ev["err_mm"] > radius
        for by in (("cpd_method",), ("cpd_method", "scenario")):
            for key, g in ev.groupby(list(by)):
                key = key if isinstance(key, tuple) else (key,)
                miss = g["miss"].to_numpy()
                row = dict(candidate=name, cpd_method=key[0],
                           scenario=key[1] if len(key) > 1 else "all", n=len(g),
                           coverage_50=float(g["cov_0.50"].mean()),
                           coverage_90=float(g["cov_0.90"].mean()),
                           median_trace_mm2=float(g["trace"].median()),
                           sent_to_check=float(g["check"].mean()), n_misses=int(miss.sum()),
                           misses_caught=float(g["check"][miss].mean()) if miss.any() else np.nan,
                           least_sent_fold_mean=float(np.nanmean(least[str(key[0])]))
                           if len(key) == 1 else np.nan)  # fmt: skip
                rows.append(row)
    cols = ["candidate", "cpd_method", "scenario"]
    return pd.DataFrame(rows).sort_values(cols, ignore_index=True)


def markdown(df: pd.DataFrame, digits: int = 3) -> str:
    """A pipe table."""

    def fmt(v):
        return f"{v:.{digits}g}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(map(str, df.columns)) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


def spread(df: pd.DataFrame, k: int) -> pd.DataFrame:
    """``k`` rows per CPD method, evenly over each method's rows (every scenario represented)."""
    parts = []
    for _, g in df.groupby("cpd_method"):
        idx = np.unique(np.linspace(0, len(g) - 1, min(k, len(g))).round().astype(int))
        parts.append(g.iloc[idx])
    return pd.concat(parts) if parts else df.iloc[:0]
