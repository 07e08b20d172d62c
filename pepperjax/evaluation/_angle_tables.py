"""Angle-test evaluation (thesis §3.3.3): per-axis errors, Tables 3-2 and 3-3, counting rules.

Errors are taken in the test-platform frame P (eq. 3-26), per axis as absolute differences between
the set cutting point (eq. 3-25) and the computed one, and in total as their Euclidean norm:
``e_total = sqrt(e_x^2 + e_y^2 + e_z^2)``. Input is the ``results`` table of ``pepperjax
estimate`` (columns ``method, alpha_deg, beta_deg, status, ex_mm, ey_mm, ez_mm, total_mm``).

Two counting rules exist for "within L mm" (the thesis and its journal version differ):

* **per measurement** (the thesis's Table 3-3): the share of all measurements whose error is under
  the limit. A measurement that produced no cutting point counts as a miss.
* **per position** (the journal version, Eizentals & Oka 2016): a position (alpha, beta) counts when
  the mean total error of its fruits is under the limit.
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib import resources

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from .._errors import InputError
from .._status import FITTED

__all__ = [
    "AXES",
    "METHOD_PREFIX",
    "axis_errors",
    "error_by_inclination",
    "inclination_deg",
    "per_measurement_frequency",
    "per_position_counts",
    "subset_frequency",
    "table_3_2",
    "table_3_3",
    "thesis_table",
]

AXES = ("ex", "ey", "ez", "total")
METHOD_PREFIX = {"affine": "aff", "rigid": "rig"}
_REQUIRED = ("method", "alpha_deg", "beta_deg", "status", "ex_mm", "ey_mm", "ez_mm", "total_mm")

# Journal version (Eizentals & Oka 2016), counted per position out of 49.
JOURNAL_PER_POSITION = {
    "affine": {25: 42, 20: 28, 15: 19},
    "rigid": {25: 39, 20: 31, 15: 11},
}
JOURNAL_BY_INCLINATION_MM = {"affine": {15: 11, 30: 15, 45: 23}, "rigid": {15: 20, 30: 18, 45: 20}}
THESIS_UP_TO_30_PCT = {25: 91.6, 20: 81.6, 15: 61.2}


def _check(rows: pd.DataFrame) -> pd.DataFrame:
    missing = [c for c in _REQUIRED if c not in rows.columns]
    if missing:
        raise InputError("rows", list(rows.columns), f"missing columns {missing}")
    return rows


def axis_errors(computed: ArrayLike, truth: ArrayLike) -> np.ndarray:
    """``(..., 4)`` absolute per-axis errors and the total, ``|truth - computed|`` (mm)."""
    c = np.asarray(computed, float)
    t = np.asarray(truth, float)
    if c.shape[-1:] != (3,) or c.shape != t.shape:
        raise InputError("computed", c, f"must be (..., 3) like truth {t.shape}")
    e = np.abs(t - c)
    return np.concatenate([e, np.linalg.norm(e, axis=-1, keepdims=True)], axis=-1)


def inclination_deg(alpha_deg: ArrayLike, beta_deg: ArrayLike, *, rule: str = "ring") -> np.ndarray:
    """Inclination of a platform position.

    ``rule="ring"``: ``max(|alpha|, |beta|)`` — the ring of the 7 x 7 grid a position lies on (the
    grouping of Fig. 3-13/3-14 and the journal's 15/30/45 deg). ``rule="tilt"``: the angle between
    the fruit axis and the vertical after the two joint rotations, ``arccos(cos a cos b)``.
    """
    a = np.radians(np.asarray(alpha_deg, float))
    b = np.radians(np.asarray(beta_deg, float))
    if rule == "ring":
        return np.maximum(np.abs(np.asarray(alpha_deg, float)), np.abs(np.asarray(beta_deg, float)))
    if rule == "tilt":
        return np.degrees(np.arccos(np.clip(np.cos(a) * np.cos(b), -1.0, 1.0)))
    raise InputError("rule", rule, "expected 'ring' or 'tilt'")


def _with_miss(rows: pd.DataFrame) -> pd.DataFrame:
    """Errors with unfitted measurements set to +inf (they are never 'within' a limit)."""
    r = rows.copy()
    miss = ~r["status"].isin(FITTED)
    for ax in AXES:
        r.loc[miss, f"{ax}_mm"] = np.inf
    return r


def table_3_2(rows: pd.DataFrame, *, ddof: int = 1) -> pd.DataFrame:
    """Table 3-2: mean and std of each error per (beta, alpha) and method (fitted measurements).

    Columns follow ``table_3_2_angle_test.csv``: ``rot_beta_deg, rot_alpha_deg,
    aff_ex_mean, aff_ex_std, ..., rig_total_std``; plus ``aff_n``/``rig_n`` (fitted counts).
    ``ddof=1`` as MATLAB's ``std``.
    """
    r = _check(rows)
    r = r[r["status"].isin(FITTED)]
    out = None
    for method, prefix in METHOD_PREFIX.items():
        g = r[r["method"] == method].groupby(["beta_deg", "alpha_deg"])
        cols = {}
        for ax in AXES:
            cols[f"{prefix}_{ax}_mean"] = g[f"{ax}_mm"].mean()
            cols[f"{prefix}_{ax}_std"] = g[f"{ax}_mm"].std(ddof=ddof)
        cols[f"{prefix}_n"] = g["total_mm"].size()
        t = pd.DataFrame(cols)
        out = t if out is None else out.join(t, how="outer")
    if out is None or out.empty:
        return pd.DataFrame(columns=["rot_beta_deg", "rot_alpha_deg"])
    out = out.reset_index().rename(
        columns={"beta_deg": "rot_beta_deg", "alpha_deg": "rot_alpha_deg"}
    )
    return out.sort_values(["rot_beta_deg", "rot_alpha_deg"]).reset_index(drop=True)


def per_measurement_frequency(
    rows: pd.DataFrame, *, limits: Sequence[float] = (25, 20, 15)
) -> pd.DataFrame:
    """Share (%) of all measurements whose error is under each limit, per method and axis."""
    r = _with_miss(_check(rows))
    recs = []
    for lim in limits:
        rec = {"limit_mm": lim}
        for method, prefix in METHOD_PREFIX.items():
            g = r[r["method"] == method]
            for ax in AXES:
                v = g[f"{ax}_mm"].to_numpy(float)
                rec[f"{prefix}_{ax}_pct"] = float(100.0 * np.mean(v < lim)) if v.size else np.nan
        recs.append(rec)
    return pd.DataFrame(recs)


def table_3_3(rows: pd.DataFrame, *, limits: Sequence[float] = (25, 20, 15)) -> pd.DataFrame:
    """Table 3-3 (per-measurement counting), columns as ``table_3_3_error_frequency.csv``."""
    return per_measurement_frequency(rows, limits=limits)


def per_position_counts(
    rows: pd.DataFrame, *, limits: Sequence[float] = (25, 20, 15)
) -> pd.DataFrame:
    """Journal counting: positions whose mean total error is under each limit, per method.

    A position's mean is over its fitted measurements; a position with none fitted counts as a
    miss. Returns ``limit_mm, method, positions_within, n_positions``.
    """
    r = _check(rows)
    recs = []
    for method in METHOD_PREFIX:
        g = r[r["method"] == method]
        if g.empty:
            continue
        fitted = g[g["status"].isin(FITTED)]
        means = fitted.groupby(["alpha_deg", "beta_deg"])["total_mm"].mean()
        positions = g.groupby(["alpha_deg", "beta_deg"]).size().index
        means = means.reindex(positions).fillna(np.inf)
        for lim in limits:
            recs.append(
                {
                    "limit_mm": lim,
                    "method": method,
                    "positions_within": int((means < lim).sum()),
                    "n_positions": len(positions),
                }
            )
    return pd.DataFrame(recs)


def subset_frequency(
    rows: pd.DataFrame,
    *,
    max_inclination_deg: float = 30.0, limits: Sequence[float] = (25, 20, 15)
) -> pd.DataFrame:
    """Per-measurement % under each limit for positions with ``|alpha|, |beta| <= max``."""
    r = _check(rows)
    keep = (r["alpha_deg"].abs() <= max_inclination_deg) & (
        r["beta_deg"].abs() <= max_inclination_deg
    )
    return per_measurement_frequency(r[keep], limits=limits)


def error_by_inclination(rows: pd.DataFrame, *, rule: str = "ring") -> pd.DataFrame:
    """Mean and std of each error by inclination and method (Fig. 3-13/3-14; fitted only)."""
    r = _check(rows)
    r = r[r["status"].isin(FITTED)].copy()
    r["inclination_deg"] = inclination_deg(r["alpha_deg"], r["beta_deg"], rule=rule)
    if rule == "tilt":
        r["inclination_deg"] = np.round(r["inclination_deg"], 0)
    agg = {f"{ax}_mm": ["mean", "std"] for ax in AXES}
    out = r.groupby(["method", "inclination_deg"]).agg(agg)
    out.columns = [f"{a}_{b}" for a, b in out.columns]
    out["n"] = r.groupby(["method", "inclination_deg"]).size()
    return out.reset_index()


def thesis_table(name: str) -> pd.DataFrame:
    """The thesis's own values, shipped with the package: ``"3-1"``, ``"3-2"`` or ``"3-3"``."""
    files = {
        "3-1": "table_3_1_prototype1_lab.csv",
        "3-2": "table_3_2_angle_test.csv",
        "3-3": "table_3_3_error_frequency.csv",
    }
    if name not in files:
        raise InputError("name", name, f"expected one of {sorted(files)}")
    with resources.files("pepperjax").joinpath("data", files[name]).open("r") as f:
        return pd.read_csv(f)
