"""``pepperjax monorail``: chapter 5's tables recomputed beside the thesis's, errata marked.

One run evaluates one :class:`pepperjax.monorail.report.Design` (the thesis's by default) and
writes into the run directory ``monorail.md`` (every printed number beside ours, with a status:
ok / erratum / model / differs), ``comparison.csv``, ``metrics.json`` (the design's figures) and,
with ``figures=true``, the chapter's figures (``fig_workspace.png``, ``fig_gain_vs_bend.png``,
``fig_cycle.png``). Sweep design parameters with Hydra's multirun, e.g.
``pepperjax monorail -m design.n_packs=2,4,6 design.max_bend_deg=55,60,90``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

from pepperjax.config import to_plain
from pepperjax.monorail import cycle, report

__all__ = ["run"]


def _design_of(cfg: Any) -> report.Design:
    """The library's design from the ``design`` section (degrees -> radians here, once)."""
    values = dict(to_plain(cfg.design))
    values["max_bend_rad"] = math.radians(float(values.pop("max_bend_deg")))
    return report.Design.from_mapping(values)


def _figures(design: report.Design, cyc: Any, out: Path) -> None:
    from pepperjax.monorail import plots

    plots.workspace(design, path=out / "fig_workspace.png")
    plots.gain_vs_bend_limit(design, path=out / "fig_gain_vs_bend.png")
    plots.cycle_timeline(*cyc, path=out / "fig_cycle.png")


def run(cfg: Any) -> dict[str, Any]:
    """Hydra task of ``pepperjax monorail``."""
    design = _design_of(cfg)
    out = Path.cwd()
    rows = report.thesis_comparison(design)
    metrics = report.evaluate(design)
    n = int(cfg.cycle.sections)
    cyc = ([float(cfg.cycle.recognition_s)] * n, [float(cfg.cycle.picking_s)] * n)
    metrics["harvest_cycle_s"] = float(cycle.harvest_cycle_s(*cyc, move_s=float(cfg.cycle.move_s)))
    md = report.to_markdown(rows)
    n_err = sum(r.status == "erratum" for r in rows)
    text = (
        "## Chapter 5 recomputed beside the thesis\n\n"
        f"Design: {dataclasses.asdict(design)}\n\n{md}\n\n"
        f"{n_err} errata marked; harvest cycle of {n} sections with assumed stage times: "
        f"{metrics['harvest_cycle_s']:.0f} s\n"
    )
    (out / "monorail.md").write_text(text)
    with (out / "comparison.csv").open("w") as f:
        f.write("where,quantity,unit,thesis,ours,status,note\n")
        for r in rows:
            f.write(",".join(json.dumps(v) if isinstance(v, str) else repr(v) for v in r) + "\n")
    (out / "metrics.json").write_text(
        json.dumps({"design": dataclasses.asdict(design), "metrics": metrics}, indent=2)
    )
    if bool(cfg.figures):
        _figures(design, (*cyc, float(cfg.cycle.move_s)), out)
    print(text)
    return metrics
