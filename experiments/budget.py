"""``pepperjax budget``: the error budget of the angle test on a rig profile (default thesis).

Each error source of the profile on alone, and each off with the rest on
(:mod:`pepperjax.budget`). The rigid motions and the cutting-point definition are applied post hoc
to the signed errors of one simulated angle test without them (``posthoc`` section: size of that
test); every other source is a small simulated angle test of its own (``sim`` section). Writes
``budget_posthoc.csv``, ``budget_sim.csv``, ``budget_shares.csv`` and ``fig_budget.png`` (each
source's effect on the mean total error, removed from the full profile, per method).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import pandas as pd

from pepperjax import budget, evaluation, io, rigfit
from pepperjax.config import pipeline_config, to_plain
from pepperjax.sim import profiles
from pepperjax.sim.builtin import builtin_dataset

log = logging.getLogger("pepperjax.budget")

__all__ = ["run"]


def _estimate(path: Path, cfg: Any) -> evaluation.DatasetRun:
    return evaluation.estimate_dataset(
        io.open_dataset(path), pipeline_config(to_plain(cfg)), methods=["affine", "rigid"]
    )


def _dataset(section: Any, cache_dir: str, prof: profiles.RigProfile) -> Path:
    return builtin_dataset(
        "angle_test",
        seed=int(section.seed),
        n_fruits=int(section.n_fruits),
        angles_deg=[float(a) for a in section.angles_deg],
        cache_dir=cache_dir,
        log=log.info,
        **profiles.dataset_options(prof, scene="angle_test"),
    )


def run(cfg: Any) -> dict[str, Any]:
    """Hydra task of ``pepperjax budget``."""
    out = Path.cwd()
    prof = profiles.from_config(to_plain(cfg.get("rig")))
    cache = str(cfg.dataset.cache_dir)
    b = cfg.budget
    # post-hoc part: one simulation without the rigid motions
    sim_prof = prof.without_rigid_motions()
    res = _estimate(_dataset(b.posthoc, cache, sim_prof), cfg)
    signed = rigfit.signed_table(
        res.estimates, res.measurements, pipeline_config(to_plain(cfg)).model
    )
    values = {name: getattr(prof, name) for name, _, _ in rigfit.PARAMS}
    post = budget.posthoc_budget(signed, values, code=prof.stem_definition == "code")
    post.to_csv(out / "budget_posthoc.csv", index=False, float_format="%.2f")
    tables = [("post hoc", post)]
    # simulated part: one small angle test per configuration
    if b.sim.enabled:

        def run_config(p: profiles.RigProfile) -> pd.DataFrame:
            return _estimate(_dataset(b.sim, cache, p), cfg).rows

        sim = budget.simulated_budget(prof, run_config)
        sim.to_csv(out / "budget_sim.csv", index=False, float_format="%.2f")
        tables.append(("simulated", sim))
    recs = []
    for kind, t in tables:
        for method, pre in (("affine", "aff"), ("rigid", "rig")):
            s = budget.shares(t, f"{pre}_total_mean")
            s.insert(0, "method", method)
            s.insert(0, "kind", kind)
            recs.append(s)
    shares = pd.concat(recs, ignore_index=True)
    shares.to_csv(out / "budget_shares.csv", index=False, float_format="%.2f")
    labelled = shares.assign(source=shares["kind"] + ": " + shares["source"])
    budget.budget_figure(labelled, out / "fig_budget.png")
    report = "\n\n".join(f"## {k}\n\n{evaluation.to_markdown(t)}" for k, t in tables)
    (out / "budget.md").write_text(report + "\n")
    print(report)
    print(f"\noutputs in {out}")
    return {"n_sources": len(shares)}
