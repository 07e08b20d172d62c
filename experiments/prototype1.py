"""``pepperjax prototype1``: Prototype I's lab test (Table 3-1), greenhouse fits and DBSCAN timing.

The same study as ``pepperjax tables scenario=prototype1``
(:func:`pepperjax.prototype1_study.run`, whose docstring lists the outputs), with its settings
in ``configs/prototype1.yaml``: ``task`` (``study``; ``fit``: the thesis rig's fit to Table 3-1
with held-out rows, :func:`pepperjax.prototype1_study.fit_study`), ``lab.*`` (seed, tables per
rig, rig profiles, registrations, set angles, tolerance, greenhouse scenes), ``timing.*``,
``fit.*`` (bank seed, tables per level, slice-offset levels, splits), ``dataset_path``,
``cache_dir``, ``figures``, ``progress``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["run"]


def run(cfg: Any) -> dict[str, Any]:
    """Hydra task of ``pepperjax prototype1``: config -> :func:`pepperjax.prototype1_study.run`."""
    from omegaconf import OmegaConf

    from pepperjax import ConfigError, InputError
    from pepperjax import prototype1_study as study

    values = OmegaConf.to_container(cfg, resolve=True)
    values.pop("hydra", None)
    try:
        settings = study.settings_from_mapping(values)
    except InputError as exc:
        raise ConfigError(str(exc.field), exc.value, exc.why) from None
    return study.run(settings, Path.cwd())
