"""Rig profiles: every systematic error source of the twin, named, with its value and source.

A :class:`RigProfile` says how the simulated Prototype II differs from an ideal one. The estimator
only ever reads the *nominal* geometry stored in a measurement (extrinsics, slider heights,
platform placement); the simulator renders and scans with the *true* geometry, the nominal one
plus the profile's errors, and records both in the measurement's metadata.

Two profiles ship:

* :data:`IDEAL` (``rig=ideal``): the twin as it always was: datasheet range noise only, true =
  nominal everywhere, the exact truth. It reproduces earlier datasets bit for bit.
* :data:`THESIS` (``rig=thesis``): the thesis's rig as its text and code describe it (the code's
  extrinsics, ``lidar_cor``, registration row, the slider's 0.4 mm), plus the sources the thesis
  names but does not size (platform misalignment, §3.3.3 "a misalignment might had been present";
  the "more like a segment" returns; "great slice-to-slice variations", §3.2.3), with values
  marked ``assumed`` or ``fitted`` (:mod:`pepperjax.rigfit`, fitted to Table 3-2's
  ``alpha <= 0`` half).

:meth:`RigProfile.table` lists every source as ``name, value, unit, source`` (docs/rig_profiles.md
is generated from it).

Frames (docs/architecture.md): errors of the platform are in M (``x`` forward, ``y`` left, ``z``
up); extrinsics as ``camera_from_lidar = (R, t)`` with ``P_C = R (P_M - (0, 0, h)) + t``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np

from .._errors import InputError

__all__ = [
    "GREENHOUSE_ONLY_SOURCES",
    "IDEAL",
    "PROFILES",
    "RIGID_MOTION_SOURCES",
    "THESIS",
    "THESIS_DOCUMENTED",
    "RigProfile",
    "dataset_options",
    "from_config",
    "get_profile",
    "scene_values",
]

#: Extrinsics rotation of the twin and of the thesis's code (``om = 0`` on ``data = [-Y, -Z, X]``):
#: x_C = -y_M, y_C = -z_M, z_C = x_M.
_R_CL = ((0.0, -1.0, 0.0), (0.0, 0.0, -1.0), (1.0, 0.0, 0.0))


@dataclass(frozen=True)
class RigProfile:
    """Named error sources of the angle-test / greenhouse rig (mm, deg, px at 1280 x 720).

    Parameters
    ----------
    name : str
    beam_noise_mm : float or None
        Independent per-beam range noise (std). None: the datasheet reading of
        :class:`~pepperjax.sim.lidar.LidarSpec` (accuracy / 3).
    range_bias_mm : float
        Range bias of the session (every beam, every measurement).
    range_bias_fruit_sd_mm : float
        Std of a per-fruit range bias (surface and colour of each fruit), drawn once per fruit.
    incidence_bias_mm : float
        Extra range on oblique surfaces, ``k (1 - |cos i|)`` (the spot elongates on the surface).
    dropout_cos : float
        Returns are lost with probability rising from 0 at ``|cos i| = dropout_cos + 0.1`` to 1 at
        ``dropout_cos`` (0: only the datasheet's grazing limit).
    mixed_pixel_prob : float
        Probability that a beam at a depth jump (silhouette edge) returns a mix of the near and
        far surfaces, ``r + w (r_far - r)``, ``w ~ U(0, 1)``.
    mixed_pixel_jump_mm : float
        Range difference between neighbouring beams that makes an edge.
    background_mm : float
        Range of the wall behind the rig, used for mixing only (no wall is rendered).
    slice_sd_mm : float
        Std of a range offset common to all beams of one slice (slice-to-slice variation).
    extrinsics_t_mm : (3,) float or None
        Nominal ``t`` of ``camera_from_lidar`` (what the estimator reads). None: the twin's
        default ``(0, 65, 5)``.
    extrinsics_dt_mm, extrinsics_drot_deg : (3,) float
        True minus nominal: translation (mm, frame C) and rotation (deg, about C's axes).
    scan_offset_mm : float or None
        Slices are centred at slider height ``H + scan_offset_mm`` (the code's ``lidar_cor``).
        None: at the nominal camera height (the twin's protocol).
    registration_row_px : float or None
        Image row (at 1280 x 720) the target's centroid must reach to be registered. None: the
        principal point row ``cc_y``.
    slider_step_mm, slider_sd_mm : float
        Slider resolution (true heights are commanded ones rounded to it) and random
        positioning error per stop (no encoder).
    platform_rot_deg, platform_offset_mm : (3,) float
        Platform mounting error: rotation about ``x_M, y_M, z_M`` and base offset in M.
    servo_bias_deg : (2,) float
        Calibration offset of the servos (alpha, beta): true = set + bias.
    servo_sd_deg : float
        Random servo error per pose.
    mount_tilt_sd_deg, mount_shift_mm, mount_shift_sd_mm : float
        Fruit mounting error: tilt of its axis off the link (std per fruit) and slide along it
        (mean and std per fruit; the hand-measured ``l3`` of eq. 3-25 is then short by the
        slide; with a platform offset along ``z_M`` this is a wrong height of the beta joint).
    fruit_shapes : {"piman", "bell"}
        Shape family of the lab fruits: ``piman`` (the twin's round cones) or ``bell`` (blockier,
        flatter cross-sections with shoulders, a larger calyx end).
    irregular_fraction : float
        Share of strongly irregular fruits (bent, one-sided) in the bell family.
    greenhouse_scan_sd_mm : float
        Greenhouse scenes only: std of the scan window's offset from its registered place, drawn
        per scene (the greenhouse test's slider was positioned by hand, by eye, thesis §3.3.3);
        the slices' recorded heights are the true ones, so only the part of the fruit scanned
        changes.
    truth : {"exact", "nominal"}
        Default evaluation truth: ``exact`` (the fruit's own cutting point) or ``nominal``
        (eq. 3-25 from the set angles and hand-measured links, as the thesis).
    stem_definition : {"axis", "code"}
        Default cutting-point definition: eq. 3-24 on the axis, or the thesis code's
        ``stem base = [0, -(s h + delta), 0]`` at depth 0 of its model frame.
    sources : mapping
        Source of each value: a thesis section / equation, a datasheet, ``assumed`` or
        ``fitted ...``. Missing names are ``assumed``.
    """

    name: str = "ideal"
    beam_noise_mm: float | None = None
    range_bias_mm: float = 0.0
    range_bias_fruit_sd_mm: float = 0.0
    incidence_bias_mm: float = 0.0
    dropout_cos: float = 0.0
    mixed_pixel_prob: float = 0.0
    mixed_pixel_jump_mm: float = 20.0
    background_mm: float = 1500.0
    slice_sd_mm: float = 0.0
    extrinsics_t_mm: tuple[float, float, float] | None = None
    extrinsics_dt_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    extrinsics_drot_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    scan_offset_mm: float | None = None
    registration_row_px: float | None = None
    slider_step_mm: float = 0.0
    slider_sd_mm: float = 0.0
    platform_rot_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    platform_offset_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    servo_bias_deg: tuple[float, float] = (0.0, 0.0)
    servo_sd_deg: float = 0.0
    mount_tilt_sd_deg: float = 0.0
    mount_shift_mm: float = 0.0
    mount_shift_sd_mm: float = 0.0
    fruit_shapes: str = "piman"
    irregular_fraction: float = 0.0
    greenhouse_scan_sd_mm: float = 0.0
    truth: str = "exact"
    stem_definition: str = "axis"
    sources: Mapping[str, str] = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self):
        if self.fruit_shapes not in ("piman", "bell"):
            raise InputError("fruit_shapes", self.fruit_shapes, "expected piman or bell")
        if self.truth not in ("exact", "nominal"):
            raise InputError("truth", self.truth, "expected exact or nominal")
        if self.stem_definition not in ("axis", "code"):
            raise InputError("stem_definition", self.stem_definition, "expected axis or code")
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in ("name", "fruit_shapes", "truth", "stem_definition", "sources"):
                continue
            if v is None:
                continue
            arr = np.asarray(v, float)
            if not np.all(np.isfinite(arr)):
                raise InputError(f.name, v, "must be finite")
            if f.name.endswith(("_sd_mm", "_sd_deg", "_prob", "_fraction")) or f.name in (
                "slider_step_mm", "beam_noise_mm", "dropout_cos",
            ):  # fmt: skip
                if np.any(arr < 0):
                    raise InputError(f.name, v, "must be >= 0")
        if not 0.0 <= self.mixed_pixel_prob <= 1.0:
            raise InputError("mixed_pixel_prob", self.mixed_pixel_prob, "must be in [0, 1]")

    # -- derived geometry ------------------------------------------------------------------

    @property
    def is_ideal(self) -> bool:
        """True when every source is off (the twin's original code path is used)."""
        return replace(self, name="ideal", truth="exact", stem_definition="axis") == IDEAL

    def camera_from_lidar(self, *, true: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Nominal (what the estimator reads) or true (what renders) ``camera_from_lidar``."""
        R = np.asarray(_R_CL, float)
        t = np.array(
            (0.0, 65.0, 5.0) if self.extrinsics_t_mm is None else self.extrinsics_t_mm, float
        )
        if not true:
            return R, t
        from scipy.spatial.transform import Rotation

        dR = Rotation.from_euler("xyz", self.extrinsics_drot_deg, degrees=True).as_matrix()
        return dR @ R, t + np.asarray(self.extrinsics_dt_mm, float)

    def without_rigid_motions(self) -> RigProfile:
        """A copy with every source that only moves the fruit rigidly (or the whole cloud
        along the beams) set to 0: :data:`RIGID_MOTION_SOURCES`. Their effect on the errors can
        be applied after the estimate (:mod:`pepperjax.rigfit`)."""
        zero = {k: (0.0,) * len(v) if isinstance(v, tuple) else 0.0
                for k in RIGID_MOTION_SOURCES for v in [getattr(self, k)]}  # fmt: skip
        return replace(self, name=f"{self.name}_sim", **zero)

    # -- reporting -------------------------------------------------------------------------

    def as_dict(self) -> dict[str, Any]:
        """JSON-able values (for measurement metadata and configs)."""
        d = asdict(self)
        d["sources"] = dict(self.sources)
        for k, v in d.items():
            if isinstance(v, tuple):
                d[k] = [float(x) for x in v]
        return d

    def table(self) -> list[dict[str, Any]]:
        """One row per source: ``name, value, unit, source``."""
        rows = []
        for f in fields(self):
            if f.name in ("name", "sources"):
                continue
            v = getattr(self, f.name)
            unit = next((u for s, u in _UNITS if f.name.endswith(s)), "")
            rows.append(
                dict(
                    name=f.name,
                    value=v if not isinstance(v, tuple) else [float(x) for x in v],
                    unit=unit,
                    source=self.sources.get(f.name, "assumed"),
                )
            )
        return rows

    def markdown(self, intervals: Mapping[str, str] | None = None) -> str:
        """The :meth:`table` as Markdown, with a credible-interval column (``intervals``: name
        -> text, e.g. from :func:`pepperjax.rigfit.posterior`; "-" where not fitted)."""
        iv = dict(intervals or {})
        lines = ["| name | value | unit | source | 90 % interval |", "|---|---|---|---|---|"]
        for r in self.table():
            v = r["value"]
            v = ", ".join(f"{x:g}" for x in v) if isinstance(v, list) else (
                f"{v:g}" if isinstance(v, float) else str(v))  # fmt: skip
            lines.append(f"| {r['name']} | {v} | {r['unit']} | {r['source']} | "
                         f"{iv.get(r['name'], '-')} |")  # fmt: skip
        return "\n".join(lines) + "\n"

    def with_values(self, **values: Any) -> RigProfile:
        """A copy with some values replaced (``name`` and sources kept unless given)."""
        unknown = sorted(set(values) - {f.name for f in fields(self)})
        if unknown:
            raise InputError(unknown[0], values[unknown[0]], "not a rig profile field")
        for k, v in list(values.items()):
            if isinstance(v, list):
                values[k] = tuple(float(x) for x in v)
        return replace(self, **values)

    @classmethod
    def coerce(cls, rig: RigProfile | str | Mapping[str, Any] | None) -> RigProfile:
        """A profile from a name (``"ideal"``, ``"thesis"``), a mapping (a config: ``base``
        names the profile it starts from, the other keys override it) or a profile."""
        if rig is None:
            return IDEAL
        if isinstance(rig, RigProfile):
            return rig
        if isinstance(rig, str):
            return get_profile(rig)
        if isinstance(rig, Mapping):
            d = dict(rig)
            if "base" in d:
                base = get_profile(str(d.pop("base")))
            else:  # a full dump (as_dict) of a derived profile names no shipped one
                base = PROFILES.get(str(d.get("name", "ideal")), IDEAL)
            d.pop("sources", None)
            return base.with_values(**d)
        raise InputError("rig", rig, "expected a profile name, a mapping or a RigProfile")


#: Sources only the greenhouse scenes read, with their defaults: an angle-test dataset's cache key
#: leaves them out, a greenhouse key names them only when they differ from the default.
GREENHOUSE_ONLY_SOURCES: dict[str, float] = {"greenhouse_scan_sd_mm": 0.0}

#: Sources that move the fruit rigidly with respect to the sensor (or all ranges by a constant):
#: the estimate follows them, so they can be applied to signed errors post hoc.
RIGID_MOTION_SOURCES = (
    "range_bias_mm", "range_bias_fruit_sd_mm", "platform_rot_deg", "platform_offset_mm",
    "servo_bias_deg", "servo_sd_deg", "mount_tilt_sd_deg", "mount_shift_mm", "mount_shift_sd_mm",
)  # fmt: skip

_UNITS = (("_mm", "mm"), ("_deg", "deg"), ("_px", "px"), ("_cos", "cos"), ("_prob", "1"),
          ("_fraction", "1"))  # fmt: skip

IDEAL = RigProfile()
"""The twin without systematic errors (the datasheet's noise, true = nominal, exact truth)."""

_DOC = {
    "beam_noise_mm": "assumed: a static URG-04LX shows ~5 mm std per beam at 1-2 m",
    "extrinsics_t_mm": "thesis Appendix A: T = [9, 78, 0] mm on data = [-Y, -Z, X], Z from 2 mm "
    "below the first slice (first slice 10 mm below H) -> (9, 66, 0) about the LIDAR at H",
    "scan_offset_mm": "thesis Appendix A: lidar_cor = 40 (slices H+10 .. H-90, downward slider)",
    "registration_row_px": "thesis Appendix A: cam_center = 360 (calibrated cc_y = 294)",
    "slider_step_mm": "thesis §3.3.1: slider movement accuracy approx. 0.4 mm, no encoder",
    "truth": "thesis §3.3.3: eq. 3-25 from the set angles, eq. 3-26 with hand constants",
    "stem_definition": "thesis Appendix A: stem base = [0, -(s h + 10), 0] (depth 0 of the model)",
    "fruit_shapes": "thesis fig. 3-10 / §3.3.5: irregularly shaped fruits are frequent",
}

THESIS_DOCUMENTED = RigProfile(
    name="thesis_documented",
    beam_noise_mm=5.0,
    extrinsics_t_mm=(9.0, 66.0, 0.0),
    scan_offset_mm=40.0,
    registration_row_px=360.0,
    slider_step_mm=0.4,
    slider_sd_mm=0.2,
    fruit_shapes="bell",
    irregular_fraction=0.2,
    truth="nominal",
    stem_definition="code",
    sources=dict(_DOC, slider_sd_mm="assumed: half the 0.4 mm step",
                 irregular_fraction="assumed"),
)
"""The thesis's rig with only what its text and code document (assumed sources at 0)."""

_FIT = "fitted: Table 3-2 cell means and stds, alpha <= 0 half (pepperjax.rigfit)"
_FITTED = (
    "platform_rot_deg", "platform_offset_mm", "servo_bias_deg", "mount_shift_mm",
    "range_bias_fruit_sd_mm", "mount_tilt_sd_deg", "mount_shift_sd_mm", "servo_sd_deg",
)  # fmt: skip
THESIS = replace(
    THESIS_DOCUMENTED.with_values(
        name="thesis",
        # simulated sources: assumed (a simulation each; not fitted)
        incidence_bias_mm=8.0,
        dropout_cos=0.25,
        mixed_pixel_prob=0.5,
        slice_sd_mm=2.0,
        # rigid motions and their random effects: fitted (means and spreads of Table 3-2)
        platform_rot_deg=(-1.58, 0.19, 0.32),
        platform_offset_mm=(-11.09, -5.46, -18.85),
        servo_bias_deg=(-1.95, -5.62),
        mount_shift_mm=24.87,
        range_bias_fruit_sd_mm=3.80,
        mount_tilt_sd_deg=1.34,
        mount_shift_sd_mm=6.96,
        servo_sd_deg=1.04,
        # the greenhouse test's hand-positioned slider: fitted to the greenhouse means
        greenhouse_scan_sd_mm=25.0,
    ),
    sources={
        **THESIS_DOCUMENTED.sources,
        **dict.fromkeys(_FITTED, _FIT),
        "range_bias_mm": "assumed 0: indistinguishable from platform_offset_mm[0] (x_M)",
        "greenhouse_scan_sd_mm": "thesis §3.3.3: the greenhouse slider 'controlled manually', "
        "positioned by eye; size fitted to the greenhouse test's mean template scores on "
        "training scenes (seeds 401-402, 60 scenes; the top of the grid 0-25 mm)",
        "stem_definition": _DOC["stem_definition"] + "; preferred by the fit (chi2 839 vs 917)",
    },
)
"""The thesis's rig: documented values plus the assumed / fitted sources (docs/rig_profiles.md)."""

PROFILES: dict[str, RigProfile] = {
    "ideal": IDEAL,
    "thesis": THESIS,
    "thesis_documented": THESIS_DOCUMENTED,
}


def get_profile(name: str) -> RigProfile:
    """The shipped profile called ``name``."""
    if name not in PROFILES:
        raise InputError("rig", name, f"unknown rig profile; known: {sorted(PROFILES)}")
    return PROFILES[name]


def from_config(rig: Mapping[str, Any] | None) -> RigProfile:
    """The profile of a ``rig`` config section: ``name`` (a shipped profile) and ``values``
    (field overrides, e.g. ``rig.values.slice_sd_mm=3``)."""
    if rig is None:
        return IDEAL
    d = dict(rig)
    prof = get_profile(str(d.get("name", "ideal")))
    values = dict(d.get("values") or {})
    return prof.with_values(**values) if values else prof


def dataset_options(rig: RigProfile, scene: str = "greenhouse") -> dict[str, Any]:
    """Keyword options of :func:`pepperjax.sim.builtin.builtin_dataset` for a profile and a
    built-in ``scene`` (``"angle_test"`` or ``"greenhouse"``): none for the ideal rig (old caches
    stay valid), else ``rig`` with every value the scene reads (so that a changed profile never
    reuses an old cache); :data:`GREENHOUSE_ONLY_SOURCES` enter a greenhouse key only when they
    differ from their defaults."""
    if rig.is_ideal:
        return {}
    d = scene_values(rig.as_dict(), scene)
    d.pop("sources")
    return {"rig": d}


def scene_values(values: Mapping[str, Any], scene: str) -> dict[str, Any]:
    """A profile's ``values`` (:meth:`RigProfile.as_dict`) as a ``scene`` reads them, for its
    cache keys and metadata: :data:`GREENHOUSE_ONLY_SOURCES` are left out of every other scene
    and out of ``"greenhouse"`` at their defaults (the keys of before they existed), and so are
    their entries in a ``sources`` mapping."""

    def read(k: str) -> bool:
        return k not in GREENHOUSE_ONLY_SOURCES or (
            scene == "greenhouse" and values[k] != GREENHOUSE_ONLY_SOURCES[k]
        )

    out = {k: v for k, v in values.items() if read(k)}
    if isinstance(out.get("sources"), Mapping):
        out["sources"] = {k: v for k, v in out["sources"].items() if read(k)}
    return out
