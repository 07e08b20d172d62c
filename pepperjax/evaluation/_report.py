"""Reports over results tables: the angle test's tables, the greenhouse scores, a sweep's runs.

Each function takes results (or a folder of them), writes its files and returns what it wrote;
the apps (``pepperjax tables``, ``greenhouse``, ``report``) only call them.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .._errors import DataError, InputError
from ._angle_tables import (
    JOURNAL_BY_INCLINATION_MM,
    JOURNAL_PER_POSITION,
    THESIS_UP_TO_30_PCT,
    error_by_inclination,
    per_position_counts,
    subset_frequency,
    table_3_2,
    table_3_3,
    thesis_table,
)
from ._compare import compare_table_3_2, compare_table_3_3, largest_differences, to_markdown
from ._greenhouse import dbscan_failures, greenhouse_summary

__all__ = [
    "THESIS_GREENHOUSE",
    "collect_sweep",
    "greenhouse_report",
    "image_errors",
    "write_angle_test_tables",
]

# Thesis §3.3.3 greenhouse figures, printed beside ours.
THESIS_GREENHOUSE = {
    "mean_score": {"affine": 0.78, "rigid": 0.69},
    "mean_score_no_dbscan_fail": {"affine": 0.82, "rigid": 0.74},
    "acceptable_of_107": {"affine": 81, "rigid": 66},
    "dbscan_failures": {"fruit_split": 10, "fruits_merged": 3},
}


def _md(title: str, df: pd.DataFrame) -> str:
    return f"### {title}\n\n{to_markdown(df)}\n"


def write_angle_test_tables(
    rows: pd.DataFrame,
    out: str | Path,
    *,
    limits: Sequence[float] = (25, 20, 15),
    max_inclination_deg: float = 30.0,
) -> str:
    """Write every table of the angle test into ``out``; returns the Markdown report.

    Files: ``table_3_2.csv``, ``table_3_3.csv`` (columns as the thesis's tables),
    ``table_per_position.csv`` (the journal's counting), ``table_up_to_30deg.csv``,
    ``error_by_inclination.csv`` and ``tables.md`` (everything beside the thesis's values).
    """
    out = Path(out)
    max_incl = float(max_inclination_deg)
    t32 = table_3_2(rows)
    t33 = table_3_3(rows, limits=limits)
    pos = per_position_counts(rows, limits=limits)
    sub = subset_frequency(rows, max_inclination_deg=max_incl, limits=limits)
    inc = error_by_inclination(rows)
    t32.to_csv(out / "table_3_2.csv", index=False, float_format="%.2f")
    t33.to_csv(out / "table_3_3.csv", index=False, float_format="%.2f")
    pos.to_csv(out / "table_per_position.csv", index=False)
    sub.to_csv(out / "table_up_to_30deg.csv", index=False, float_format="%.2f")
    inc.to_csv(out / "error_by_inclination.csv", index=False, float_format="%.2f")

    th32, th33 = thesis_table("3-2"), thesis_table("3-3")
    parts = ["## Angle test: ours (simulated twin) beside the thesis (real rig)\n"]
    parts.append(
        _md(
            "Table 3-3 — % of all measurements with total error under the limit "
            "(per-measurement counting, thesis)",
            compare_table_3_3(t33, th33),
        )
    )
    journal = []
    for method in ("affine", "rigid"):
        g = pos[pos["method"] == method]
        for _, r in g.iterrows():
            journal.append(
                {
                    "method": method,
                    "limit_mm": r["limit_mm"],
                    "ours": f"{r['positions_within']}/{r['n_positions']}",
                    "journal": f"{JOURNAL_PER_POSITION[method].get(int(r['limit_mm']), '?')}/49",
                }
            )
    parts.append(
        _md(
            "Positions whose mean total error is under the limit (per-position counting, "
            "Eizentals & Oka 2016)",
            pd.DataFrame(journal),
        )
    )
    s = sub[["limit_mm"] + [c for c in sub.columns if c.endswith("_total_pct")]].copy()
    s["thesis_pct (both methods?)"] = [
        THESIS_UP_TO_30_PCT.get(int(v), np.nan) for v in s["limit_mm"]
    ]
    parts.append(
        _md(f"Inclinations up to {max_incl:g} deg: % under the limit (per measurement)", s)
    )
    inc_t = inc[["method", "inclination_deg", "total_mm_mean", "total_mm_std", "n"]].copy()
    inc_t["journal_mean_mm"] = [
        JOURNAL_BY_INCLINATION_MM.get(m, {}).get(int(i), np.nan)
        for m, i in zip(inc_t["method"], inc_t["inclination_deg"], strict=True)
    ]
    parts.append(_md("Mean total error by inclination (ring max(|alpha|,|beta|))", inc_t))
    parts.append(
        _md("Table 3-2 — mean total error per position [mm]", compare_table_3_2(t32, th32))
    )
    parts.append(
        _md(
            "Table 3-2 — cells that differ most from the thesis",
            largest_differences(t32, th32, k=10),
        )
    )
    report = "\n".join(parts)
    (out / "tables.md").write_text(report)
    return report


def _project(points_m: np.ndarray, m: Any) -> np.ndarray:
    from ..cloud import project_to_image

    return np.asarray(
        project_to_image(
            np.asarray(points_m, np.float32).reshape(-1, 3),
            m.camera,
            m.camera_from_lidar,
            m.image_height_mm,
        )
    )


def image_errors(rows: pd.DataFrame, measurements: dict[str, Any]) -> np.ndarray:
    """Image-plane distance of computed vs true cut, converted to mm at the fruit's depth
    (frame M: x is the forward distance); NaN without truth or cutting point."""
    out = np.full(len(rows), np.nan)
    for i, (_, r) in enumerate(rows.iterrows()):
        m = measurements.get(r["measurement_id"])
        if m is None or m.truth is None or not np.isfinite(r["cp_m_x"]):
            continue
        cp = np.array([r["cp_m_x"], r["cp_m_y"], r["cp_m_z"]])
        tr = np.asarray(m.truth.cutting_point_mm, float)
        px = _project(np.stack([cp, tr]), m)
        depth = max(float(tr[0]), 1.0)
        mm_per_px = depth / float(np.mean(np.asarray(m.camera.fc)))
        out[i] = float(np.linalg.norm(px[0] - px[1])) * mm_per_px
    return out


def greenhouse_report(rows: pd.DataFrame, out: str | Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Write ``greenhouse_scores.csv``, ``dbscan_failures.csv`` and ``greenhouse.md`` (beside
    the thesis's figures) for scored rows (:func:`pepperjax.evaluation.score_rows`); returns
    ``(summary, dbscan_failures)``."""
    out = Path(out)
    summary = greenhouse_summary(rows)
    fails = dbscan_failures(rows)
    summary.to_csv(out / "greenhouse_scores.csv", index=False, float_format="%.3f")
    fails.to_csv(out / "dbscan_failures.csv", index=False)
    md = [
        "## Greenhouse (simulated twin) — objective scores\n",
        to_markdown(summary, floatfmt=".2f"),
        "\n### DBSCAN failures\n",
        to_markdown(fails),
    ]
    if "score_template" in rows.columns and set(rows["method"]) >= {"affine", "rigid"}:
        from ._template import THESIS_PAIRS, method_pairs

        pairs = pd.DataFrame([dict(count="ours", **method_pairs(rows)),
                              dict(count="thesis", **THESIS_PAIRS)])  # fmt: skip
        md += ["\n### Affine against rigid, visual template score (fruits)\n", to_markdown(pairs)]
    md += [
        "\n### Thesis (real greenhouse, visual score)\n",
        "```\n" + json.dumps(THESIS_GREENHOUSE, indent=1) + "\n```",
    ]
    (out / "greenhouse.md").write_text("\n".join(md))
    return summary, fails


def _overrides(items: Sequence[str]) -> dict[str, str]:
    out = {}
    for item in items:
        key, _, value = str(item).partition("=")
        out[key.lstrip("+~")] = value
    return out


def collect_sweep(sweep_dir: str | Path) -> pd.DataFrame:
    """One row per (run, method) of a sweep directory: every ``metrics.json`` below it (written
    by ``pepperjax estimate`` / ``sweep``), the run's overrides as columns. A run that failed
    (a ``failed.json`` in its folder) is one row with its error in column ``failed``."""
    root = Path(sweep_dir)
    if not root.is_dir():
        raise InputError("SWEEP_DIR", str(root), "no such directory")
    rows = []
    for path in sorted(root.rglob("metrics.json")):
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            print(f"report: skipping unreadable {path}: {exc}")
            continue
        ov = _overrides(data.get("overrides", []))
        for method, metrics in (data.get("metrics") or {}).items():
            if method.startswith("_") or not isinstance(metrics, dict):
                continue
            row = {"run": str(path.parent.relative_to(root)), **ov, "method": method}
            for k, v in metrics.items():
                if isinstance(v, dict):
                    row.update({f"{k}.{kk}": vv for kk, vv in v.items()})
                else:
                    row[k] = v
            rows.append(row)
    for path in sorted(root.rglob("failed.json")):
        try:
            data = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            data = {"error": f"unreadable failed.json ({exc})"}
        ov = _overrides(data.get("overrides", []))
        rows.append({"run": str(path.parent.relative_to(root)), **ov, "method": None,
                     "failed": str(data.get("error", "failed"))})
    if not rows:
        raise DataError(f"no metrics.json under {root}: is it a sweep directory?")
    return pd.DataFrame(rows)
