"""Dataset -> estimates -> the results table (:mod:`._schema` documents its columns)."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd

from .._errors import DataError, InputError
from .._status import FITTED, Status
from ..pipeline import PipelineConfig, PoseEstimate, estimate_batch
from ._platform import platform_point

__all__ = ["DatasetRun", "estimate_dataset", "estimate_rows", "summarize"]

_log = logging.getLogger("pepperjax.evaluation")


def _vec(v: Any) -> list[float]:
    if v is None:
        return [float("nan")] * 3
    return [float(x) for x in np.asarray(v, float).reshape(3)]


def _fruit_ids(values: list[Any]) -> pd.Series:
    """Integers (nullable ``Int64``) when every given id is a whole number, else text."""
    given = [v for v in values if v is not None and str(v) != ""]
    try:
        ints = [int(str(v)) for v in given]
    except ValueError:
        return pd.Series(["" if v is None else str(v) for v in values], dtype=object)
    if given and all(str(i) == str(v).strip() for i, v in zip(ints, given, strict=True)):
        return pd.Series(
            [pd.NA if v is None or str(v) == "" else int(str(v)) for v in values], dtype="Int64"
        )
    return pd.Series(["" if v is None else str(v) for v in values], dtype=object)


def estimate_rows(
    estimates: Iterable[PoseEstimate],
    measurements: dict[str, Any],
    *,
    to_platform: Callable[[Any, Any], Any] | None = platform_point,
) -> pd.DataFrame:
    """One row per (measurement, method): the columns of ``results.parquet`` (see
    :data:`pepperjax.evaluation.COLUMNS`).

    ``to_platform(point_M, measurement) -> point_P`` converts a cutting point into the angle-test
    platform frame (eq. 3-26, default :func:`pepperjax.evaluation.platform_point`); without it (or
    without truth) the platform columns are NaN. An estimate whose measurement is not in
    ``measurements`` (an unreadable file) gets a row with its status and empty measurement columns.
    """
    rows, fruit = [], []
    for est in estimates:
        m = measurements.get(est.measurement_id)
        md = dict(getattr(m, "metadata", None) or {})
        truth = getattr(m, "truth", None)
        cp_m = est.cutting_point
        cp_p = to_platform(cp_m, m) if to_platform is not None and cp_m is not None else None
        true_p = None
        if truth is not None:
            true_p = getattr(truth, "cutting_point_platform_mm", None)
            if true_p is None and to_platform is not None:
                true_p = to_platform(truth.cutting_point_mm, m)
        cpv, tv = _vec(cp_p), _vec(true_p)
        err = [abs(a - b) for a, b in zip(cpv, tv, strict=True)]
        total = float(np.sqrt(sum(e * e for e in err)))
        cp_mv = _vec(cp_m)
        true_m = _vec(truth.cutting_point_mm if truth is not None else None)
        fruit.append(md.get("fruit_id", getattr(truth, "fruit_id", None)))
        row = {
            "measurement_id": est.measurement_id,
            "method": est.method,
            "fruit_id": None,
            "alpha_deg": float(md.get("alpha_deg", np.nan)),
            "beta_deg": float(md.get("beta_deg", np.nan)),
            "occlusion": str(md.get("occlusion", md.get("occlusion_type", ""))),
            "status": str(est.status),
            "reason": est.reason,
            "ex_mm": err[0],
            "ey_mm": err[1],
            "ez_mm": err[2],
            "total_mm": total,
            "cp_x": cpv[0],
            "cp_y": cpv[1],
            "cp_z": cpv[2],
            "true_x": tv[0],
            "true_y": tv[1],
            "true_z": tv[2],
            "cp_m_x": cp_mv[0],
            "cp_m_y": cp_mv[1],
            "cp_m_z": cp_mv[2],
            "true_m_x": true_m[0],
            "true_m_y": true_m[1],
            "true_m_z": true_m[2],
            "err3d_m_mm": float(np.linalg.norm(np.subtract(cp_mv, true_m))),
            "roll_deg": np.degrees(est.roll) if est.roll is not None else np.nan,
            "pitch_deg": np.degrees(est.pitch) if est.pitch is not None else np.nan,
            "yaw_deg": np.degrees(est.yaw) if est.yaw is not None else np.nan,
            "n_points": est.n_points,
            "n_segment": est.n_segment,
            "n_clusters": est.n_clusters,
            "n_cluster": est.n_cluster,
            "cpd_iter": int(np.asarray(est.result.n_iter)) if est.result is not None else -1,
        }
        for stage, sec in est.timings_s.items():
            row[f"t_{stage}_s"] = float(sec)
        rows.append(row)
    df = pd.DataFrame(rows)
    if len(df):
        df["fruit_id"] = _fruit_ids(fruit).array
    return df


@dataclass
class DatasetRun:
    """What :func:`estimate_dataset` returns.

    Attributes
    ----------
    rows : the results table (one row per measurement and method).
    estimates : the :class:`~pepperjax.pipeline.PoseEstimate` of each row, in the same order.
    measurements : id -> the measurement, or a light copy without images (see
        ``keep_measurements``); unreadable files are absent.
    """

    rows: pd.DataFrame
    estimates: list[PoseEstimate]
    measurements: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class _Light:
    """What the result rows and figures need of a measurement (images dropped to bound memory)."""

    id: str
    metadata: MappingProxyType | dict
    truth: Any
    image_height_mm: float
    camera: Any
    camera_from_lidar: Any


def _light(m: Any) -> _Light:
    return _Light(m.id, m.metadata, m.truth, m.image_height_mm, m.camera, m.camera_from_lidar)


def estimate_dataset(
    dataset: Any,
    cfg: PipelineConfig,
    *,
    methods: Sequence[str] | None = None,
    ids: Sequence[str] | None = None,
    batch_size: int = 1,
    progress: Any = None,
    keep_measurements: bool = False,
    to_platform: Callable[[Any, Any], Any] | None = platform_point,
) -> DatasetRun:
    """Every measurement of a dataset through the pipeline, and the results table.

    Parameters
    ----------
    dataset : pepperjax.io.Dataset
        An opened dataset (``ids``, ``get(id)``).
    cfg : PipelineConfig
    methods : sequence of {"rigid", "affine"}, optional
        Default ``[cfg.cpd.method]``.
    ids : sequence of str, optional
        The measurements to run (default: all of the dataset, in its order).
    batch_size, progress
        See :func:`pepperjax.pipeline.estimate_batch`; ``progress`` is a tqdm-like bar.
    keep_measurements : bool
        Keep the full measurements (images) in :attr:`DatasetRun.measurements` (figures and the
        posterior need them); otherwise light copies.
    to_platform
        See :func:`estimate_rows`.

    Returns
    -------
    DatasetRun
        A file that cannot be read gets one row per method with status ``unreadable`` (after the
        others), and never stops the run.
    """
    methods = list(methods or [cfg.cpd.method])
    ids = list(dataset.ids if ids is None else ids)
    if not all(isinstance(i, str) for i in ids):
        raise InputError("ids", ids, "expected measurement ids (str)")
    if not ids:
        raise DataError(f"no measurements found in {getattr(dataset, 'root', dataset)}")
    infos: dict[str, Any] = {}
    unreadable: list[PoseEstimate] = []
    truncated: dict[str, str] = {}

    def stream():
        for mid in ids:
            try:
                m = dataset.get(mid)
            except Exception as exc:  # an unreadable file never stops the run
                # one line on the console; the traceback goes to the run's log file
                _log.warning("unreadable %s: %s", mid, exc, exc_info=exc)
                reason = f"{type(exc).__name__}: {exc}"
                for mth in methods:
                    unreadable.append(
                        PoseEstimate(mid, mth, Status.UNREADABLE, reason=reason)
                    )
                if progress is not None:
                    progress.update(1)
                continue
            infos[m.id] = m if keep_measurements else _light(m)
            if getattr(m, "truncated", None):
                truncated[m.id] = m.truncated
            yield m

    t0 = time.perf_counter()
    estimates = estimate_batch(stream(), cfg, methods, batch_size=batch_size, progress=progress)
    wall = time.perf_counter() - t0
    for est in estimates:  # the truncation first, then its downstream symptom
        cut = truncated.get(est.measurement_id)
        if cut and not est.reason.startswith(cut):
            est.reason = f"{cut}; {est.reason}" if est.reason else cut
    estimates = estimates + unreadable
    rows = estimate_rows(estimates, infos, to_platform=to_platform)
    if len(rows):
        rows["wall_s_per_measurement"] = wall / max(len(infos), 1)
    return DatasetRun(rows, estimates, infos)


def summarize(rows: pd.DataFrame, *, limits: Sequence[float] = (25, 20, 15)) -> dict[str, Any]:
    """Per-method summary of a results table: counts by status, mean/median total error and the
    % of measurements under each limit (unfitted measurements count as misses, as a robot would
    see them), mean stage timings."""
    out: dict[str, Any] = {}
    for method, g in rows.groupby("method"):
        fitted = g[g["status"].isin(FITTED)]
        tot = g["total_mm"].to_numpy(float)
        has_truth = np.isfinite(tot)
        skipped = g["status"] == Status.UNREADABLE
        s: dict[str, Any] = {
            "n": len(g),
            "n_found": len(g),  # files found: one row per file and method, always
            "n_fitted": len(fitted),
            "n_failed": int(len(g) - len(fitted) - skipped.sum()),  # read, not fitted
            "n_skipped": int(skipped.sum()),  # unreadable: no fit attempted
            "status": g["status"].value_counts().to_dict(),
        }
        if has_truth.any():
            t = np.where(g["status"].isin(FITTED), tot, np.inf)
            ok = np.isfinite(t)
            s["mean_total_mm"] = float(np.mean(t[ok])) if ok.any() else float("nan")
            s["median_total_mm"] = float(np.median(t[ok])) if ok.any() else float("nan")
            for lim in limits:
                s[f"pct_total_under_{lim}"] = float(100.0 * np.mean(t < lim))
        for col in [c for c in g.columns if c.startswith("t_") and c.endswith("_s")]:
            s[f"mean_{col}"] = float(g[col].mean())
        out[str(method)] = s
    return out
