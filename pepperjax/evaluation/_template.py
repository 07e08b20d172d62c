"""Greenhouse visual template (thesis §3.3.3, Fig. 3-16): the score the thesis gave by eye.

The thesis had no surveyed stem positions in the greenhouse: it projected the computed cutting
point "together with the calculated center axis of the fruit" onto the recognition image and gave
1 / 0.75 / 0.5 / 0.25 / 0 points "based on how close it was to the stem" (Fig. 3-16). The
template's drawing is not in the text, so its bands here are ours (``assumed``): the image-plane
distance between the projected computed and true cutting points, in mm at the fruit's depth
(``fc / depth`` px per mm), within 10 / 20 / 30 / 45 mm (on the stem / at its base / on the
fruit's top / on the fruit) for 1 / 0.75 / 0.5 / 0.25 points; a projected axis more than 30 deg
off the fruit's costs one band (the eye judges the drawn axis too). No result: 0.

:func:`template_rows` adds the score beside the objective 3-D score of
:func:`pepperjax.evaluation.score_rows`; :func:`method_pairs` counts fruits where both methods
did well, one did better, or both failed (the thesis: 47 / 38 affine / 18 rigid / 4 of 107).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike

from .._errors import InputError
from .._status import FITTED
from ._greenhouse import score_distance

__all__ = [
    "TEMPLATE_AXIS_TOLERANCE_DEG",
    "TEMPLATE_BANDS",
    "THESIS_PAIRS",
    "method_pairs",
    "template_geometry",
    "template_rows",
    "template_score",
]

#: (upper image-plane distance in mm at the fruit's depth, points): assumed bands of Fig. 3-16.
TEMPLATE_BANDS: tuple[tuple[float, float], ...] = ((10.0, 1.0), (20.0, 0.75), (30.0, 0.5),
                                                   (45.0, 0.25))  # fmt: skip
#: A projected axis further off the true one than this costs one band (assumed).
TEMPLATE_AXIS_TOLERANCE_DEG = 30.0
#: Length of the drawn axis segment (mm) used to measure its direction in the image.
_AXIS_MM = 40.0
#: Thesis §3.3.3: fruits (of 107) where both methods were similarly good, affine better, rigid
#: better, both failed.
THESIS_PAIRS = {"both_good": 47, "affine_better": 38, "rigid_better": 18, "both_failed": 4}


def template_score(
    distance_mm: ArrayLike,
    axis_error_deg: ArrayLike,
    bands: Sequence[tuple[float, float]] = TEMPLATE_BANDS,
    axis_tolerance_deg: float = TEMPLATE_AXIS_TOLERANCE_DEG,
) -> np.ndarray:
    """Template points: the band of ``distance_mm``, one band (0.25) less where the axis error
    exceeds ``axis_tolerance_deg``; non-finite distance -> 0, non-finite axis error -> no
    penalty."""
    pts = score_distance(distance_mm, bands=bands)
    ax = np.asarray(axis_error_deg, float)
    off = np.isfinite(ax) & (ax > axis_tolerance_deg)
    return np.where(off, np.maximum(pts - 0.25, 0.0), pts)


def _project(points_m: np.ndarray, m: Any) -> np.ndarray:
    from ..cloud import project_to_image

    pts = np.asarray(points_m, np.float32).reshape(-1, 3)
    return np.asarray(project_to_image(pts, m.camera, m.camera_from_lidar, m.image_height_mm))


def template_geometry(
    cut_m: ArrayLike, axis_m: ArrayLike, true_cut_m: ArrayLike, true_axis_m: ArrayLike, m: Any
) -> tuple[float, float]:
    """Image-plane distance (mm at the true cut's depth, ``x_M``) between the projected cutting
    points and the angle (deg) between the projected axes (tip -> stem end) of measurement
    ``m`` (its ``camera``, ``camera_from_lidar``, ``image_height_mm``)."""
    c, a = np.asarray(cut_m, float), np.asarray(axis_m, float)
    t, ta = np.asarray(true_cut_m, float), np.asarray(true_axis_m, float)
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(t))):
        return float("nan"), float("nan")
    px = _project(np.stack([c, c + _AXIS_MM * a, t, t + _AXIS_MM * ta]), m)
    depth = max(float(t[0]), 1.0)
    mm_per_px = depth / float(np.mean(np.asarray(m.camera.fc, float)))
    dist = float(np.linalg.norm(px[0] - px[2])) * mm_per_px
    u, v = px[1] - px[0], px[3] - px[2]
    nu, nv = float(np.linalg.norm(u)), float(np.linalg.norm(v))
    if nu < 1e-6 or nv < 1e-6 or not np.all(np.isfinite(a)):
        return dist, float("nan")
    cos = float(np.clip(np.dot(u, v) / (nu * nv), -1.0, 1.0))
    return dist, float(np.degrees(np.arccos(cos)))


def template_rows(
    rows: pd.DataFrame,
    estimates: Sequence[Any],
    measurements: Mapping[str, Any],
    bands: Sequence[tuple[float, float]] = TEMPLATE_BANDS,
    axis_tolerance_deg: float = TEMPLATE_AXIS_TOLERANCE_DEG,
) -> pd.DataFrame:
    """``rows`` with ``template_dist_mm``, ``template_axis_deg`` and ``score_template``.

    ``estimates`` are the pose estimates of ``rows`` in the same order
    (:class:`~pepperjax.evaluation.DatasetRun`); unfitted rows or rows without truth score 0.
    """
    if len(estimates) != len(rows):
        raise InputError("estimates", len(estimates), f"expected one per row ({len(rows)})")
    dist = np.full(len(rows), np.nan)
    ang = np.full(len(rows), np.nan)
    for i, (est, mid, status) in enumerate(zip(estimates, rows["measurement_id"],
                                               rows["status"], strict=True)):  # fmt: skip
        m = measurements.get(mid)
        if (m is None or m.truth is None or status not in FITTED
                or est.cutting_point is None or est.axis is None):  # fmt: skip
            continue
        dist[i], ang[i] = template_geometry(est.cutting_point, est.axis,
                                            m.truth.cutting_point_mm, m.truth.axis, m)  # fmt: skip
    out = rows.copy()
    out["template_dist_mm"] = dist
    out["template_axis_deg"] = ang
    out["score_template"] = template_score(dist, ang, bands, axis_tolerance_deg)
    return out


def method_pairs(rows: pd.DataFrame, score: str = "score_template") -> dict[str, int]:
    """Per measurement, affine against rigid on ``score``: both good (equal and > 0), affine
    better, rigid better, both failed (both 0), as the thesis counted its 107 fruits."""
    if score not in rows.columns:
        raise InputError("score", score, f"not a column of rows: {list(rows.columns)[:6]}...")
    p = rows.pivot_table(index="measurement_id", columns="method", values=score, aggfunc="first")
    if not {"affine", "rigid"} <= set(p.columns):
        raise InputError("rows", sorted(p.columns), "needs both methods, affine and rigid")
    a, r = p["affine"].fillna(0.0), p["rigid"].fillna(0.0)
    return {
        "both_good": int(((a == r) & (a > 0)).sum()),
        "affine_better": int((a > r).sum()),
        "rigid_better": int((r > a).sum()),
        "both_failed": int(((a == 0) & (r == 0)).sum()),
    }
