"""``pepperjax greenhouse``: greenhouse scenes with both methods -> objective scores.

Scores (see :mod:`pepperjax.evaluation`) by bands of the distance between the computed and the
true cutting point, in 3D and in the recognition image; mean score per method and occlusion type,
with and without DBSCAN failures, which are split into "fruit split" and "fruits merged".
Writes ``results.parquet``, ``greenhouse_scores.csv``, ``dbscan_failures.csv``, ``greenhouse.md``
and Fig. 3-17-like projections of a few results per occlusion type.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from pepperjax import evaluation as ev
from pepperjax.config import run_estimates, to_plain

__all__ = ["run"]


def run(cfg: Any) -> dict[str, Any]:
    """Hydra task of ``pepperjax greenhouse``."""
    t0 = time.perf_counter()
    res = run_estimates(to_plain(cfg), keep_measurements=True)
    rows, out = res.rows, Path.cwd()
    if len(rows):
        rows["err_image_mm"] = ev.image_errors(rows, res.measurements)
    rows = ev.score_rows(rows)
    rows = ev.template_rows(rows, res.estimates, res.measurements)  # Fig. 3-16's visual score
    ev.write_results(rows, out / "results.parquet", csv=False)
    summary, fails = ev.greenhouse_report(rows, out)
    if cfg.evaluation.get("figures", True):
        from pepperjax.evaluation import figures

        figures.greenhouse_projections(res.estimates, res.measurements, out)
    print((out / "greenhouse.md").read_text())
    n = len(res.measurements)
    print(f"\n{n} measurements in {time.perf_counter() - t0:.1f} s; outputs in {out}")
    return {"summary": summary.to_dict(orient="records"), "dbscan": fails.to_dict(orient="records")}
