"""``pepperjax posterior dataset.path=DIR measurement=ID [posterior=laplace|emcee]``.

One measurement through the pipeline, then its stem posterior
(:func:`pepperjax.posterior.stem_posterior` with the configured strategy): prints the estimate
with its 90 % region and P(capture), writes ``corner.png`` and ``region.png`` (the 90 % credible
ellipsoid on the registration image) into the Hydra run directory.

The primary config is ``configs/posterior_app.yaml`` (``configs/posterior/`` is the method group
that ``pepperjax estimate posterior=...`` shares).
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger("pepperjax.posterior")

__all__ = ["run"]


def run(cfg: Any) -> dict[str, Any]:
    """Hydra task of ``pepperjax posterior``."""
    from pepperjax import pipeline
    from pepperjax.config import open_measurements, pipeline_config, posterior_settings, to_plain
    from pepperjax.posterior import (
        Laplace,
        PosteriorSettings,
        figures,
        needs_touch_check,
        platform_of,
        posterior_of,
    )

    plain = to_plain(cfg)
    ds, ids = open_measurements(plain["dataset"], log=log.info, rig=plain.get("rig"))
    mid = cfg.get("measurement")
    mid = ids[0] if mid in (None, "") else str(mid)
    m = ds.get(mid)
    method = str(cfg.get("cpd_method") or "affine")
    pcfg = pipeline_config(plain, method=method)
    est = pipeline.estimate(m, pcfg)
    if not est.fitted:
        print(f"{mid}: no cutting point ({est.status}: {est.reason})")
        return {"id": mid, "status": str(est.status)}
    settings = posterior_settings(plain["posterior"])
    if settings is None or settings.method is None:
        settings = dataclasses.replace(settings or PosteriorSettings(), method=Laplace())
    post = posterior_of(est, settings, platform=platform_of(m), model=pcfg.model)
    here = Path.cwd()
    print(f"measurement {mid} ({method} CPD)")
    print(post.summary())
    check = needs_touch_check(post, settings.threshold_for(method))
    print(f"needs_touch_check: {check}")
    if m.truth is not None:
        t = np.asarray(m.truth.cutting_point_mm, float)
        err = float(np.linalg.norm(t - post.point_estimate))
        print(f"truth: ({', '.join(f'{v:.1f}' for v in t)}) mm; robot's error {err:.1f} mm; "
              f"inside the 90 % region: {post.contains(t, 0.9)}")  # fmt: skip
    cpath = figures.corner_figure(post, here / "corner.png")
    rpath = figures.region_figure(post, m, here / "region.png", est)
    print(f"corner plot: {cpath}\nregion on the image: {rpath}")
    return {"id": mid, "p_capture": post.p_capture, "needs_touch_check": check}
