"""``pepperjax estimate`` (and ``pepperjax sweep``): every measurement through the pipeline.

Writes into the Hydra run directory ``results.parquet`` / ``results.csv`` (one row per measurement
and method, columns in ``docs/results_schema.md``), ``metrics.json`` (a summary per method, read by
``pepperjax report``) and prints the summary.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pepperjax import evaluation
from pepperjax.config import run_estimates, to_plain

__all__ = ["run"]


def run(cfg: Any) -> dict[str, Any]:
    """Hydra task of ``pepperjax estimate`` / ``pepperjax sweep``."""
    plain = to_plain(cfg)
    rows = run_estimates(plain).rows
    here = Path.cwd()
    evaluation.write_results(rows, here / "results.parquet")
    metrics = evaluation.summarize(rows, limits=tuple(int(v) for v in cfg.evaluation.limits_mm))
    overrides = {}
    try:
        from hydra.core.hydra_config import HydraConfig

        overrides = {"overrides": list(HydraConfig.get().overrides.task)}
    except Exception:
        pass
    (here / "metrics.json").write_text(
        json.dumps(
            {**overrides, "config": plain, "metrics": metrics}, indent=2, default=str
        )
    )
    for method, s in metrics.items():
        line = ", ".join(
            f"{k}={v:.1f}" if isinstance(v, float) else f"{k}={v}"
            for k, v in s.items()
            if not k.startswith("mean_t_")
        )
        print(f"[{method}] {line}")
    print(f"results: {here / 'results.parquet'}")
    return metrics
