"""Greenhouse evaluation (thesis §3.3.3): an objective version of the visual score.

The thesis projected the computed cutting point and axis onto the recognition image and gave points
by how close they fell to the stem (its Fig. 3-16 template), then averaged the points per method and
occlusion type. With simulated ground truth the same idea becomes a measured distance, in 3D and in
the image, scored by bands. The bands (defaults below) are ours: 1 point within half the cutter's
opening (15 mm: the cut succeeds), then 0.75 / 0.5 / 0.25 for being within 1.5 / 2 / 3 times that
(the touch sensor finds the stem nearby), 0 beyond or without a result.

In the image the distance is measured in pixels between the projections of the two cutting points
and converted to the bands through the pixel size of a millimetre at the fruit's depth
(``fc / depth``), so that both scores use the same bands in mm.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from .._errors import InputError
from .._status import FITTED, Status

__all__ = [
    "DEFAULT_BANDS",
    "dbscan_failures",
    "greenhouse_summary",
    "score_distance",
    "score_rows",
]

#: (upper distance in mm, points) bands, checked in order; beyond the last: 0 points.
DEFAULT_BANDS: tuple[tuple[float, float], ...] = (
    (15.0, 1.0),
    (22.5, 0.75),
    (30.0, 0.5),
    (45.0, 0.25),
)


def score_distance(
    distance_mm: ArrayLike, *, bands: Sequence[tuple[float, float]] = DEFAULT_BANDS
) -> np.ndarray:
    """Points of each distance by bands: the first band whose limit it is under; NaN/inf -> 0."""
    d = np.asarray(distance_mm, float)
    limits = np.array([b[0] for b in bands], float)
    points = np.array([b[1] for b in bands], float)
    if np.any(np.diff(limits) <= 0):
        raise InputError("bands", bands, "limits must increase")
    out = np.zeros_like(d)
    ok = np.isfinite(d)
    idx = np.searchsorted(limits, d[ok], side="left")
    out[ok] = np.where(idx < len(points), points[np.minimum(idx, len(points) - 1)], 0.0)
    return out


def score_rows(
    rows: pd.DataFrame, *, bands: Sequence[tuple[float, float]] = DEFAULT_BANDS
) -> pd.DataFrame:
    """Add ``score_3d`` (and ``score_image`` when ``err_image_mm`` exists) to the results rows.

    ``err3d_m_mm`` is the 3D distance between computed and true cutting point (frame M).
    Unfitted measurements score 0.
    """
    if "err3d_m_mm" not in rows.columns:
        raise InputError("rows", list(rows.columns), "needs the column 'err3d_m_mm'")
    r = rows.copy()
    fitted = r["status"].isin(FITTED).to_numpy()
    d3 = np.where(fitted, r["err3d_m_mm"].to_numpy(float), np.inf)
    r["score_3d"] = score_distance(d3, bands=bands)
    if "err_image_mm" in r.columns:
        di = np.where(fitted, r["err_image_mm"].to_numpy(float), np.inf)
        r["score_image"] = score_distance(di, bands=bands)
    return r


def dbscan_failures(rows: pd.DataFrame) -> pd.DataFrame:
    """DBSCAN failures per method, split into "fruit split" and "fruits merged" (thesis: 10 + 3)."""
    recs = []
    for method, g in rows.groupby("method"):
        recs.append(
            {
                "method": method,
                "fruit_split": int((g["status"] == Status.DBSCAN_SPLIT).sum()),
                "fruits_merged": int((g["status"] == Status.DBSCAN_MERGED).sum()),
                "total": int(g["status"].isin([Status.DBSCAN_SPLIT, Status.DBSCAN_MERGED]).sum()),
                "n": len(g),
            }
        )
    return pd.DataFrame(recs)


def greenhouse_summary(rows: pd.DataFrame) -> pd.DataFrame:
    """Mean score per method and occlusion type (I-IV and all), with and without DBSCAN failures.

    Also the thesis's "acceptable" count: results scoring at least 0.5.
    """
    if "score_3d" not in rows.columns:
        rows = score_rows(rows)
    recs = []
    for method, g in rows.groupby("method"):
        groups = [("all", g)] + [(str(k), v) for k, v in g.groupby("occlusion")]
        for occ, h in groups:
            clean = h[~h["status"].isin([Status.DBSCAN_SPLIT, Status.DBSCAN_MERGED])]
            rec = {
                "method": method,
                "occlusion": occ,
                "n": len(h),
                "mean_score_3d": float(h["score_3d"].mean()),
                "mean_score_3d_no_dbscan_fail": float(clean["score_3d"].mean())
                if len(clean)
                else np.nan,
                "acceptable": int((h["score_3d"] >= 0.5).sum()),
            }
            if "score_image" in h.columns:
                rec["mean_score_image"] = float(h["score_image"].mean())
            if "score_template" in h.columns:  # the thesis's visual score (Fig. 3-16)
                rec["mean_score_template"] = float(h["score_template"].mean())
            recs.append(rec)
    return pd.DataFrame(recs)
