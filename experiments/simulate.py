"""``pepperjax simulate SCENARIO ...``: write a simulated dataset (:mod:`pepperjax.sim.scenes`).

The primary config is ``configs/simulate.yaml``; the word after ``simulate`` picks
``configs/scenario/<word>.yaml``. Top-level keys ``out_dir``, ``seed``, ``n_fruits``,
``angles_deg``, ``n_jobs``, ``progress``; scenario keys ``camera_scale``, ``lidar`` and the
scenario's own. Every value is checked by :func:`pepperjax.config.simulate_settings`; a wrong one
raises :class:`pepperjax.ConfigError` naming the key.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pepperjax.config import simulate_settings, to_plain

__all__ = ["run"]


def run(cfg: Any) -> dict[str, Any]:
    """Generate the dataset; prints and returns the summary (also ``out_dir/simulate.json``)."""
    from pepperjax.sim import scenes

    kw = simulate_settings(to_plain(cfg))
    name = kw.pop("scenario")
    out_dir = Path(kw.pop("out_dir")).expanduser()
    fn = scenes.angle_test if name == "angle_test" else scenes.greenhouse
    if name == "prototype1":  # Prototype I's tests (thesis §3.2.3)
        from pepperjax.sim import prototype1

        fn = prototype1.write_dataset
    summary = fn(out_dir, **kw)
    summary["scenario"] = name
    summary["settings"] = {k: (v.name if hasattr(v, "accuracy_near_mm") else v)
                           for k, v in kw.items()}  # fmt: skip
    (out_dir / "simulate.json").write_text(json.dumps(summary, indent=2, default=str))
    print(
        f"[pepperjax] {name}: {summary['n_written']} measurements "
        f"({summary['n_failed']} failed) in {summary['seconds']:.1f} s, "
        f"{summary['bytes'] / 1e6:.1f} MB -> {out_dir}"
    )
    return summary
