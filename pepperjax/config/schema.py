"""Typed configs: Hydra structured configs (dataclasses in the ConfigStore) of the apps.

They mirror the library's parameter objects, so an override of a wrong type or an unknown key is
refused by Hydra when the config is composed, naming the key. Range checks and the conversion to
library objects happen in one place, :func:`pepperjax.config.pipeline_config`.

How the YAML files use them: a primary config lists ``base_<name>`` first in its defaults
(``estimate.yaml``: ``- base_estimate``); a group option whose keys depend on the option lists its
base (``model/cone.yaml``: ``- base_cone``). Registered by :func:`register` (the dispatcher and the
config test call it).

Adding to the schema
--------------------
* A key of an existing section (e.g. ``evaluation.truth``, ``stem.definition``): add a field with
  its default to that section's dataclass below (``EvaluationConf``, or a new ``StemConf`` field
  in ``EstimateConf``), and read it in :func:`pepperjax.config.pipeline_config`.
* A new group (e.g. ``rig`` with ``configs/rig/ideal.yaml``, ``thesis.yaml``): write its
  dataclass, add a field ``rig: Any = None`` (or ``rig: RigConf = field(default_factory=RigConf)``)
  to the primary dataclass that uses it, put ``- rig: ideal`` in that primary's YAML defaults,
  and store a base here if the options differ in keys (as the fruit models do).
* Untyped sections (``posterior``, ``piezo.sensor``, the acquire config) are ``Any``: their apps
  or the library check them.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from typing import Any

from ..monorail.report import Design as MonorailDesign
from ..vision import VisionParams

__all__ = [
    "BudgetAppConf",
    "BudgetConf",
    "BudgetTestConf",
    "CPDConf",
    "CloudConf",
    "ConeConf",
    "CycleConf",
    "DatasetConf",
    "DbscanConf",
    "DesignConf",
    "DetectTaskConf",
    "DetectorConf",
    "EstimateConf",
    "EvaluationConf",
    "HalfEllipsoidConf",
    "LabConf",
    "MonorailConf",
    "PiezoConf",
    "Prototype1Conf",
    "RigConf",
    "ScenarioConf",
    "SimulateConf",
    "StabilityTaskConf",
    "StemConf",
    "SuperellipsoidConf",
    "SweepTaskConf",
    "TimingConf",
    "register",
]

_CACHE = "${oc.env:PEPPERJAX_CACHE,${oc.env:HOME}/.cache/pepperjax}"


@dataclass
class DatasetConf:
    """Where the measurements come from: ``path`` (a dataset folder) or, with ``path: null``, the
    built-in simulated set ``name`` (:func:`pepperjax.sim.builtin.builtin_dataset`)."""

    name: str = "angle_test"
    path: str | None = None
    cache_dir: str = _CACHE
    seed: int = 0
    n_fruits: int = 10
    angles_deg: list[float] | None = None
    limit: int | None = None  # at most this many measurements
    type_weights: list[float] | None = None  # greenhouse: occlusion types I-IV (null: equal)


def _mirror(cls: type, name: str, skip: tuple[str, ...] = ()) -> type:
    """A config dataclass with the fields, types and defaults of a library dataclass."""
    hints = typing.get_type_hints(cls)
    fields = [
        (f.name, hints[f.name], field(default=f.default))
        for f in dataclasses.fields(cls)
        if f.name not in skip
    ]
    out = dataclasses.make_dataclass(name, fields)
    out.__doc__ = f"Mirror of :class:`{cls.__module__}.{cls.__name__}` (same keys and defaults)."
    return out


VisionConf = _mirror(VisionParams, "VisionConf", skip=("reference_size",))


@dataclass
class DbscanConf:
    eps: float = 10.0  # mm
    min_pts: int = 15


@dataclass
class CloudConf:
    """:class:`pepperjax.pipeline.CloudParams` (``dbscan.eps`` is its ``eps_mm``)."""

    depth_mm: list[float] = field(default_factory=lambda: [100.0, 500.0])
    lateral_mm: list[float] = field(default_factory=lambda: [-200.0, 200.0])
    segment_mode: str = "mask"
    dbscan: DbscanConf = field(default_factory=DbscanConf)
    min_points: int = 30
    split_ratio: float = 0.3
    merged_width_mm: float = 65.0
    interpolation: str = "linear"
    equalize: str = "mask"


@dataclass
class ConeConf:
    """The half truncated cone (:class:`pepperjax.models.TruncatedCone`); ``grid`` (n of the
    n x n surfaces) and ``delta`` (cutting point above the top, mm) are pipeline settings kept
    beside the shape."""

    _target_: str = "pepperjax.models.TruncatedCone"
    r_bottom: float = 15.0
    r_top: float = 20.0
    length: float = 80.0
    grid: int = 50
    delta: float = 10.0


@dataclass
class HalfEllipsoidConf:
    """The half ellipsoid of revolution (:class:`pepperjax.models.HalfEllipsoid`)."""

    _target_: str = "pepperjax.models.HalfEllipsoid"
    radius: float = 18.0
    length: float = 80.0
    grid: int = 50
    delta: float = 10.0


@dataclass
class SuperellipsoidConf:
    """The tapered superellipsoid fitted with the pose after CPD
    (:func:`pepperjax.shapes.superellipsoid_model`): the prior-mean shape (mm; exponents and
    taper unitless) and the fit's noise, Cauchy scale (mm) and effective point count."""

    _target_: str = "pepperjax.shapes.superellipsoid_model"
    a: float = 16.76
    b: float = 17.83
    length: float = 86.41
    e1: float = 0.478
    e2: float = 1.121
    taper: float = 0.346
    noise_mm: float = 2.0
    loss_scale_mm: float = 1.5
    n_eff: float = 30.0
    discrepancy_mm: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    posterior_scale: float = 1.0
    extent_margin_mm: float = 2.0
    extent_sd_mm: float = 0.0
    tol: float = 1e-4
    cluster_pick_min_points: int = 0
    cluster_pick_min_share: float = 0.15
    grid: int = 50
    delta: float = 10.0


@dataclass
class CPDConf:
    """:class:`pepperjax.pipeline.CPDParams`; ``method`` is a name of ``strategies`` (the M-steps,
    ``_target_`` nodes), or ``both`` (affine and rigid, as the thesis compared) or ``all``;
    ``batch_size`` is :func:`pepperjax.pipeline.estimate_batch`'s."""

    method: str = "both"
    w: float = 0.1
    strategies: dict[str, Any] = field(
        default_factory=lambda: {
            "affine": {"_target_": "pepperjax.cpd.Affine"},
            "rigid": {"_target_": "pepperjax.cpd.Rigid"},
        }
    )
    max_iter: int = 30
    tol: float = 1e-5
    batch_size: int = 1
    coarse_stride: int = 1
    coarse_iter: int = 0


@dataclass
class EvaluationConf:
    limits_mm: list[float] = field(default_factory=lambda: [25.0, 20.0, 15.0])
    max_inclination_deg: float = 30.0
    figures: bool = True
    truth: str | None = None  # exact | nominal (null: the rig profile's default)


@dataclass
class RigConf:
    """The rig profile (:func:`pepperjax.sim.profiles.from_config`): a shipped profile and
    field overrides; it builds the built-in dataset and sets the default truth rules."""

    name: str = "ideal"
    values: dict[str, Any] = field(default_factory=dict)


@dataclass
class StemConf:
    definition: str | None = None  # axis (eq. 3-24) | code (the thesis code); null: the rig's


@dataclass
class EstimateConf:
    """Primary config of ``estimate``, ``tables``, ``greenhouse`` and ``sweep``."""

    dataset: DatasetConf = field(default_factory=DatasetConf)
    vision: VisionConf = field(default_factory=VisionConf)  # type: ignore[valid-type]
    cloud: CloudConf = field(default_factory=CloudConf)
    model: Any = None  # a model option (ConeConf, HalfEllipsoidConf)
    cpd: CPDConf = field(default_factory=CPDConf)
    evaluation: EvaluationConf = field(default_factory=EvaluationConf)
    posterior: Any = None  # configs/posterior/ (checked by pepperjax.posterior)
    rig: RigConf = field(default_factory=RigConf)
    stem: StemConf = field(default_factory=StemConf)
    pipeline: Any = None  # configs/pipeline/: prototype2 (default) | prototype1
    scenario: Any = None  # tables: null (the angle test) | prototype1 (pepperjax.prototype1_study)
    prototype1: Any = None  # tables scenario=prototype1: the study's settings (checked there)
    seed: int = 0
    progress: bool = True


@dataclass
class BudgetTestConf:
    """Size of one simulated angle test of the budget (``pepperjax budget``)."""

    enabled: bool = True
    seed: int = 1
    n_fruits: int = 2
    angles_deg: list[float] = field(default_factory=lambda: [-45.0, -30, -15, 0, 15, 30, 45])


@dataclass
class BudgetConf:
    posthoc: BudgetTestConf = field(default_factory=BudgetTestConf)
    sim: BudgetTestConf = field(
        default_factory=lambda: BudgetTestConf(n_fruits=1, angles_deg=[-45.0, 0.0, 45.0])
    )


@dataclass
class BudgetAppConf(EstimateConf):
    """Primary config of ``budget``: the estimate settings plus the budget's test sizes."""

    budget: BudgetConf = field(default_factory=BudgetConf)


@dataclass
class ScenarioConf:
    """A simulated scenario (:mod:`pepperjax.sim.scenes`); keys of the other scenario are null."""

    name: str = "angle_test"
    n_fruits: int = 10
    camera_scale: float = 0.25
    lidar: str = "URG-04LX"
    lab_seed: int | None = None  # angle test
    type_weights: list[float] | None = None  # greenhouse
    p_touch: float | None = None  # greenhouse
    repeats: int | None = None  # prototype1: Table 3-1 grids
    set_angles_deg: list[float] | None = None  # prototype1: Table 3-1's set angles
    rig: str | None = None  # prototype1: pepperjax.sim.prototype1.RIGS


@dataclass
class SimulateConf:
    """Primary config of ``simulate``."""

    scenario: ScenarioConf = field(default_factory=ScenarioConf)
    out_dir: str = "???"
    seed: int = 0
    n_fruits: int | None = None
    angles_deg: list[float] = field(default_factory=lambda: [-45.0, -30, -15, 0, 15, 30, 45])
    n_jobs: int = 2
    progress: bool = True


@dataclass
class DetectorConf:
    """:func:`pepperjax.touch.detect_stream` options (``recal_period_s`` in seconds)."""

    n_calib: int = 20
    n_debounce: int = 3
    release: float = 0.5
    recal_period_s: float = 600.0


@dataclass
class PiezoConf:
    """Primary config of ``piezo``; ``piezo_task`` is one of the task schemas below."""

    piezo_task: Any = None
    seed: int = 0
    source: str = "sim"  # sim | mcap
    log_path: str | None = None
    level: str = "packets"  # packets | energies
    write_log: bool = False
    sensor: dict[str, Any] = field(default_factory=dict)  # PiezoSpec overrides (checked by app)
    detector: DetectorConf = field(default_factory=DetectorConf)


@dataclass
class SweepTaskConf:
    name: str = "sweep"
    f_start_hz: float = 1000.0
    f_stop_hz: float = 150000.0
    step_hz: float = 100.0
    n_repeats: int = 10
    period_s: float = 0.013
    fit: bool = True
    n_fit_modes: int = 6


@dataclass
class StabilityTaskConf:
    name: str = "stability"
    candidates_hz: list[float] = field(default_factory=lambda: [49400.0, 71000.0])
    n_runs: int = 10
    n_packets: int = 6000
    period_s: float = 0.1


@dataclass
class DetectTaskConf:
    name: str = "detect"
    drive_hz: float = 71000.0
    n_stems: int = 100
    n_leaves: int = 100
    movement_minutes: float = 30.0
    period_s: float = 0.013
    thresholds: list[float] = field(default_factory=lambda: [0.05, 0.065, 0.08])
    report_thresholds: list[float] = field(default_factory=lambda: [0.05, 0.065, 0.08])
    n_traces: int = 3


# --- ``pepperjax monorail`` (chapter 5)


_TYPES = {"int": int, "float": float}


def _design_fields() -> list[tuple[str, type, Any]]:
    """The library's :class:`Design` fields (nothing written twice), the bend limit in degrees."""
    out = []
    for f in dataclasses.fields(MonorailDesign):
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


# --- ``pepperjax prototype1`` (§3.2)


@dataclass
class LabConf:
    """The simulated lab test: seed, tables per rig, rig profiles, registrations, greenhouse."""

    seed: int = 4
    repeats: int = 12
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
class P1FitConf:
    """``task=fit``: the thesis rig's fit (estimation bank seed, tables per slice-offset level,
    the levels, the held-out splits; the first split's fit is the ``thesis`` rig)."""

    seed: int = 10
    repeats: int = 6
    slice_sd_mm: list[float] = field(default_factory=lambda: [0.0, 1.5, 3.0, 6.0])
    splits: list[str] = field(default_factory=lambda: ["pitch", "roll"])
    level_effect: bool = True  # fit the manipulator error shared per table and set angle


@dataclass
class Prototype1Conf:
    """Primary config of ``prototype1``."""

    task: str = "study"  # study | fit | cpd (pepperjax.prototype1_study.fit_study, cpd_study)
    lab: LabConf = field(default_factory=LabConf)
    timing: TimingConf = field(default_factory=TimingConf)
    fit: P1FitConf = field(default_factory=P1FitConf)
    dataset_path: str | None = None
    cache_dir: str = _CACHE
    figures: bool = True
    progress: bool = True


def register() -> None:
    """Store the schemas in Hydra's ConfigStore (idempotent)."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.store(name="base_estimate", node=EstimateConf)
    cs.store(name="base_simulate", node=SimulateConf)
    cs.store(name="base_budget", node=BudgetAppConf)
    cs.store(name="base_piezo", node=PiezoConf)
    cs.store(group="piezo_task", name="base_sweep", node=SweepTaskConf)
    cs.store(group="piezo_task", name="base_stability", node=StabilityTaskConf)
    cs.store(group="piezo_task", name="base_detect", node=DetectTaskConf)
    cs.store(name="base_monorail", node=MonorailConf)
    cs.store(name="base_prototype1", node=Prototype1Conf)
    cs.store(group="model", name="base_cone", node=ConeConf)
    cs.store(group="model", name="base_half_ellipsoid", node=HalfEllipsoidConf)
    cs.store(group="model", name="base_superellipsoid", node=SuperellipsoidConf)
