"""``pepperjax prototype1``: Prototype I's lab test (Table 3-1), greenhouse fits and DBSCAN timing.

The same study as ``pepperjax tables scenario=prototype1``
(:func:`pepperjax.prototype1_study.run`, whose docstring lists the outputs), with its settings
in ``configs/prototype1.yaml``: ``lab.*`` (seed, tables per rig, rig profiles, registrations,
set angles, tolerance, greenhouse scenes), ``timing.*``, ``dataset_path``, ``cache_dir``,
``figures``, ``progress``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["LabConf", "Prototype1Conf", "TimingConf", "register", "run"]

_CACHE = "${oc.env:PEPPERJAX_CACHE,${oc.env:HOME}/.cache/pepperjax}"


@dataclass
class LabConf:
    """The simulated lab test: seed, tables per rig, rig profiles, registrations, greenhouse."""

    seed: int = 1
    repeats: int = 10
    rigs: list[str] = field(default_factory=lambda: ["ideal", "thesis"])
    registrations: list[str] = field(default_factory=lambda: ["icp"])
    angles_deg: list[float] = field(default_factory=lambda: [90.0, 75.0, 60.0])
    tolerance_deg: float = 2.0
    n_greenhouse: int = 1


@dataclass
class TimingConf:
    """DBSCAN timing on one thesis-like scan (``enabled: false`` skips it)."""

    enabled: bool = True
    seed: int = 7
    subset_points: int = 6422


@dataclass
class Prototype1Conf:
    """Primary config of ``prototype1``."""

    lab: LabConf = field(default_factory=LabConf)
    timing: TimingConf = field(default_factory=TimingConf)
    dataset_path: str | None = None
    cache_dir: str = _CACHE
    figures: bool = True
    progress: bool = True


def register() -> None:
    """Store the schema in Hydra's ConfigStore (idempotent)."""
    from hydra.core.config_store import ConfigStore

    ConfigStore.instance().store(name="base_prototype1", node=Prototype1Conf)


register()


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
