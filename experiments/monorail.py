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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pepperjax.config import to_plain
from pepperjax.monorail import cycle, report

__all__ = ["CycleConf", "DesignConf", "MonorailConf", "register", "run"]

_TYPES = {"int": int, "float": float}


def _design_fields() -> list[tuple[str, type, Any]]:
    """The library's :class:`Design` fields (nothing written twice), the bend limit in degrees."""
    out = []
    for f in dataclasses.fields(report.Design):
        if f.name == "max_bend_rad":
            out.append(("max_bend_deg", float, field(default=math.degrees(f.default))))
        else:
            out.append((f.name, _TYPES[str(f.type)], field(default=f.default)))
    return out


#: Typed ``design`` section: :class:`pepperjax.monorail.report.Design` with ``max_bend_deg``.
DesignConf = dataclasses.make_dataclass("DesignConf", _design_fields())


@dataclass
class CycleConf:
    """Stage times of the harvest-cycle estimate (s); the thesis gives none: assumptions."""

    sections: int = 10
    recognition_s: float = 107.0  # 75.4 s image search over 1 m + 31.4 s laser scan (ch. 3)
    picking_s: float = 60.0
    move_s: float = 5.0


@dataclass
class MonorailConf:
    """Primary config of ``monorail``."""

    design: Any = field(default_factory=DesignConf)
    cycle: CycleConf = field(default_factory=CycleConf)
    figures: bool = True


def register() -> None:
    """Store the schema in Hydra's ConfigStore (idempotent)."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name="base_monorail", node=MonorailConf)


register()


def design_of(cfg: Any) -> report.Design:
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
    design = design_of(cfg)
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
