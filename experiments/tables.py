"""``pepperjax tables``: the angle test with both CPD methods -> Tables 3-2 / 3-3 and figures.

Without ``dataset.path`` it runs on the built-in default, the simulated angle test (generated once
and cached) of the rig profile ``rig`` (``rig=thesis``: the thesis's rig, scored with its truth
rules; ``evaluation.truth`` and ``stem.definition`` override them). Writes into the run
directory: ``results.parquet``, ``table_3_2.csv``, ``table_3_3.csv`` (columns as the thesis's
tables), ``table_per_position.csv`` (the journal's counting), ``table_up_to_30deg.csv``,
``error_by_inclination.csv``, ``tables.md`` (everything beside the thesis's values) and figures
(``fig_3_12_heatmaps.png``, ``fig_3_13_inclination.png``, ``fig_3_6_fit_*.png``).
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

from pepperjax import evaluation as ev
from pepperjax.config import pipeline_config, run_estimates, to_plain
from pepperjax.sim import profiles

log = logging.getLogger("pepperjax.tables")

__all__ = ["run"]


def run(cfg: Any) -> dict[str, Any]:
    """Hydra task of ``pepperjax tables``."""
    t0 = time.perf_counter()
    plain = to_plain(cfg)
    scenario = (plain.get("scenario") or {}).get("name", "angle_test")
    if scenario == "prototype1":  # Table 3-1, Fig. 3-6/3-7, DBSCAN timing
        from pepperjax import prototype1_study

        return prototype1_study.run(prototype1_study.settings_from_config(plain), Path.cwd())
    if scenario != "angle_test":
        from pepperjax import ConfigError

        raise ConfigError("scenario", scenario, "expected prototype1 (or none: the angle test)")
    pcfg = pipeline_config(plain)
    # truth and cutting-point rules: configured, else the rig profile's (ideal: exact + axis)
    rig = profiles.from_config(plain.get("rig"))
    truth, stem = ev.resolve_rules(cfg.evaluation.get("truth"), cfg.stem.definition, rig)
    ev.check_stem_model(stem, pcfg.model)  # before the estimation, not after it
    res = run_estimates(plain)
    rows = ev.with_rules(res.rows, res.estimates, res.measurements, pcfg.model,
                      truth, stem)  # fmt: skip
    out = Path.cwd()
    ev.write_results(rows, out / "results.parquet", csv=False)
    limits = tuple(int(v) for v in cfg.evaluation.limits_mm)
    report = ev.write_angle_test_tables(
        rows, out, limits=limits, max_inclination_deg=float(cfg.evaluation.max_inclination_deg)
    )
    if cfg.evaluation.get("figures", True) and len(rows):
        from pepperjax.evaluation import figures

        figures.error_heatmaps(rows, out / "fig_3_12_heatmaps.png")
        figures.error_vs_inclination(rows, out / "fig_3_13_inclination.png")
        figures.fit_views(res.estimates, pcfg.model, pcfg.grid, out, res.measurements)
    metrics = ev.summarize(rows, limits=limits)
    wall = time.perf_counter() - t0
    n = len(res.measurements)
    metrics["_run"] = {"wall_s": wall, "n_measurements": n, "grid": int(cfg.model.grid)}
    (out / "metrics.json").write_text(json.dumps({"metrics": metrics}, indent=2, default=str))
    print(report)
    print(
        f"\n{n} measurements x {rows['method'].nunique()} methods at grid "
        f"{int(cfg.model.grid)} in {wall:.1f} s; outputs in {out}"
    )
    return metrics
