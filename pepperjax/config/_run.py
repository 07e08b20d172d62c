"""A configured dataset run: the ``dataset`` section opened, every measurement estimated, the
posterior columns added when a posterior is configured (the study loop of ``estimate``,
``tables``, ``greenhouse`` and ``sweep``)."""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import pandas as pd

from .. import evaluation
from ..evaluation import DatasetRun
from ._convert import _num, dataset_path, methods_of, pipeline_config, posterior_settings

__all__ = ["open_measurements", "run_estimates"]

log = logging.getLogger("pepperjax.estimate")


def open_measurements(
    section: Mapping[str, Any], *, log: Any = print, rig: Mapping[str, Any] | None = None
) -> tuple[Any, list[str]]:
    """``(dataset, ids)`` of a ``dataset`` section: the opened dataset and the ids to run
    (``dataset.limit`` applied)."""
    from .. import io

    ds = io.open_dataset(dataset_path(section, log=log, rig=rig))
    ids = list(ds.ids)
    limit = section.get("limit")
    if limit is not None:
        ids = ids[: _num("dataset", "limit", limit, int, 0)]
    return ds, ids


def run_estimates(cfg: Mapping[str, Any], *, keep_measurements: bool = False) -> DatasetRun:
    """The configured dataset through :func:`pepperjax.evaluation.estimate_dataset` (plus the
    posterior columns of :func:`pepperjax.posterior.posterior_columns` when ``posterior.method``
    is set), with a progress bar unless ``progress`` is false. Config errors are raised before
    any measurement runs; a failed posterior leaves NaNs in its row, never stops the run."""
    if (cfg.get("pipeline") or {}).get("name", "prototype2") == "prototype1":
        from ..prototype1 import run_configured  # Prototype I's estimator (thesis §3.2.2)

        return run_configured(cfg, keep_measurements=keep_measurements)
    ds, ids = open_measurements(cfg["dataset"], log=log.info, rig=cfg.get("rig"))
    post = posterior_settings(cfg.get("posterior"))
    want_post = post is not None and post.method is not None
    # the scene checks are posterior evidence only: without a posterior they are not computed
    pcfg, methods = replace(pipeline_config(cfg), scene_checks=want_post), methods_of(cfg)
    progress = None
    if cfg.get("progress", True) and ids:
        from tqdm.auto import tqdm

        progress = tqdm(total=len(ids), desc="estimate", unit="meas")
    try:
        res = evaluation.estimate_dataset(
            ds,
            pcfg,
            methods=methods,
            ids=ids,
            batch_size=int(cfg["cpd"].get("batch_size", 1)),
            progress=progress,
            keep_measurements=keep_measurements or want_post,
        )
    finally:
        if progress is not None:
            progress.close()
    if want_post:
        res.rows = _add_posterior(res, post, pcfg.model)
    return res


def _add_posterior(res: DatasetRun, settings: Any, model: Any) -> pd.DataFrame:
    from ..posterior import posterior_columns

    extra = []
    for est in res.estimates:
        try:
            cols = posterior_columns(
                est, res.measurements.get(est.measurement_id), settings, model=model
            )
        except Exception as exc:  # a failed posterior leaves NaNs, never kills the run
            log.warning("posterior of %s failed: %s", est.measurement_id, exc)
            cols = {}
        extra.append(cols)
    return pd.concat([res.rows, pd.DataFrame(extra, index=res.rows.index)], axis=1)
