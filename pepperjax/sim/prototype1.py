"""Prototype I's tests as a twin: the lab cylinder (§3.2.3, Table 3-1) and greenhouse scenes.

Lab test. A cylinder on a 2-DOF manipulator in front of the slider; the URG-04LX-UG01 scans it in
100 horizontal slices (§3.2.2: from 125 mm below the target centre, 250 mm at 2.5 mm steps;
100 x 682 = 68,200 points, the count §3.2.4 times DBSCAN on) inside a walled room; a webcam
65 mm above the laser line takes the registration image with the target centred on its
horizontal centre line. Everything is computed with exact ray/solid intersections in NumPy, so a
measurement takes milliseconds.

Set angles. Table 3-1 prints set angles of 60, 75 and 90 deg while §3.2.3 says "0°, 15° and 30°":
the table measures ``90 deg`` minus the incline from the vertical (90 = upright), which is also
how §3.2.3 reports the greenhouse fits (see :func:`pepperjax.prototype1.table_angles`). The
manipulator here is ``R = Ry(90 - pitch) Rx(90 - roll)`` (eq. 3-13/3-14 with yaw 0).

Protocol. §3.2.3: "measurement for 9 different angle configurations was acquired and analyzed":
one scan per setting. A *table* here is the same: one scan per (roll, pitch) setting;
``repeats`` independent tables (new manipulator and sensor errors each) show how much one such
table varies.

Greenhouse scenes (§3.2.3, Fig. 3-6/3-7): two fruits side by side at the orientations of the
thesis's printed ``R_1`` / ``R_2`` (positions assumed, 420-450 mm ahead, about 80 mm apart as in
``T_2 - T_1``), leaves behind them; one measurement per fruit (the camera centred on it). The
fruits are closed truncated cones on a rounded tip, 34-46 mm wide and 82 mm long: close to, but
not, the fitted model (half a truncated cone, 30-50 mm wide, 80 mm long).

Rig profiles (:class:`~pepperjax.sim.profiles.RigProfile`, fields read here): ``beam_noise_mm``
(None: the UG01 datasheet, +-30 mm as 3 sigma), ``range_bias_mm``, ``slice_sd_mm`` (one range
offset per slice), ``incidence_bias_mm``, ``slider_sd_mm`` (std of each hand-made step of the
slider; the steps accumulate, the estimator assumes exact 2.5 mm), ``servo_bias_deg`` and
``servo_sd_deg`` (the manipulator's (roll, pitch) offset and per-pose error std; a
:class:`Prototype1Rig`'s ``servo_sd_axes_deg`` gives the std per axis and
``servo_level_sd_deg`` the std of an error shared by a table's scans at one set angle; Table 3-1
angles: true = set + bias + shared + noise). :data:`RIGS` holds ``ideal``,
``thesis`` (fitted to Table 3-1's rows with set pitch 90 and 60) and ``thesis-assumed`` (the
values before the fit).

Datasets. :func:`write_dataset` writes both tests in the dataset format
(:class:`pepperjax.io.DatasetWriter`, one MCAP file per measurement, with
:class:`pepperjax.io.Truth`); ``pepperjax simulate prototype1`` calls it.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .. import geometry
from .._errors import InputError
from ..lidar_spec import URG04LX_UG01, LidarSpec
from ..prototype1 import Prototype1Config
from .profiles import RigProfile

__all__ = [
    "GREENHOUSE_FRUITS",
    "RIGS",
    "SET_ANGLES_DEG",
    "LabCylinder",
    "LabMeasurement",
    "Prototype1Rig",
    "camera_of",
    "greenhouse_measurement",
    "lab_measurement",
    "lab_study",
    "lab_test",
    "level_offsets",
    "servo_level_sd_of",
    "servo_sd_of",
    "simulate_settings",
    "to_measurement",
    "write_dataset",
]

#: Table 3-1's set angles (deg, 90 = upright).
SET_ANGLES_DEG = (90.0, 75.0, 60.0)


@dataclass(frozen=True)
class Prototype1Rig(RigProfile):
    """A :class:`~pepperjax.sim.profiles.RigProfile` whose manipulator spread may differ per
    axis: ``servo_sd_axes_deg`` (roll, pitch; deg) replaces ``servo_sd_deg`` when given.

    ``servo_level_sd_deg`` (roll, pitch; deg): the std of an error shared by every scan of one
    table at the same set angle of that axis (a joint's repeatable error at a commanded
    position, or a set angle read off the protractor once per level), drawn anew per table.
    """

    servo_sd_axes_deg: tuple[float, float] | None = None
    servo_level_sd_deg: tuple[float, float] | None = None

    def __post_init__(self):
        super().__post_init__()
        for name in ("servo_sd_axes_deg", "servo_level_sd_deg"):
            v = getattr(self, name)
            if v is not None and (np.shape(v) != (2,) or np.any(np.asarray(v, float) < 0)):
                raise InputError(name, v, "expected (roll, pitch) >= 0")


def servo_sd_of(rig: RigProfile) -> np.ndarray:
    """The manipulator's per-pose error std (roll, pitch) of a rig profile (deg)."""
    axes = getattr(rig, "servo_sd_axes_deg", None)
    return np.asarray(axes if axes is not None else (rig.servo_sd_deg,) * 2, float)


def servo_level_sd_of(rig: RigProfile) -> np.ndarray:
    """The std (roll, pitch) of the manipulator's error shared per table and set angle (deg)."""
    v = getattr(rig, "servo_level_sd_deg", None)
    return np.zeros(2) if v is None else np.asarray(v, float)


def level_offsets(
    seed: int, repeat: int, angles_deg: tuple[float, ...], rig: RigProfile
) -> dict[tuple[int, float], float]:
    """Table ``repeat``'s shared manipulator errors: ``{(axis, set angle): deg}``, axis 0 roll,
    1 pitch (zero without ``servo_level_sd_deg``). Each draw has its own generator, seeded by
    ``(seed, repeat, axis, angle)``: independent of the other angles and of the scans' draws."""
    sd = servo_level_sd_of(rig)
    out = {}
    for axis in (0, 1):
        for a in angles_deg:
            z = 0.0
            if sd[axis] > 0:
                rng = np.random.default_rng([int(seed), 3, int(repeat), axis, round(a * 100)])
                z = float(sd[axis] * rng.standard_normal())
            out[(axis, float(a))] = z
    return out


_ASSUMED_SOURCES = {
    "beam_noise_mm": "datasheet: URG-04LX-UG01 +-30 mm to 1 m, read as 3 sigma",
    "incidence_bias_mm": "assumed: Prototype II's value",
    "slider_sd_mm": "assumed: hand-moved by a teaching box (§3.2.1), no encoder",
}

#: The rig before the fit (``thesis-assumed``): documented and assumed values, the offset the
#: mean of the whole of Table 3-1. Kept to compare with the fitted ``thesis`` rig.
_THESIS_ASSUMED = Prototype1Rig(
    name="thesis-assumed",
    slice_sd_mm=6.0,
    incidence_bias_mm=8.0,
    slider_sd_mm=0.5,
    servo_bias_deg=(1.21, 4.16),
    servo_sd_deg=2.5,
    sources={
        **_ASSUMED_SOURCES,
        "slice_sd_mm": "assumed: §3.2.4 'great slice-to-slice variations', 3x Prototype II's",
        "servo_bias_deg": "from Table 3-1: mean (calculated - set) of all 9 rows, roll and pitch",
        "servo_sd_deg": "assumed: a hand-set 2-DOF manipulator (Table 3-1 roll spread 3.5)",
    },
)

#: The ``thesis`` rig: ``thesis-assumed`` with its unknown error sources fitted
#: (:func:`pepperjax.prototype1_study.fit_rig`, ``pepperjax prototype1 task=fit``) on the six
#: Table 3-1 rows with set pitch 90 or 60 (the three with set pitch 75 held out), estimation
#: bank seed 10, 6 tables per slice-offset level; docs/prototype1.md lists the fit.
_THESIS_FITTED = dict(
    slice_sd_mm=0.0,
    servo_bias_deg=(1.41, 4.72),
    servo_sd_axes_deg=(1.64, 0.0),
    servo_level_sd_deg=(2.95, 0.0),
)

RIGS: dict[str, RigProfile] = {
    "ideal": RigProfile(name="ideal"),
    "thesis": Prototype1Rig(
        name="thesis",
        incidence_bias_mm=8.0,
        slider_sd_mm=0.5,
        **_THESIS_FITTED,
        sources={
            **_ASSUMED_SOURCES,
            "slice_sd_mm": "fitted (Table 3-1 rows with set pitch 90, 60; profile over 0/1.5/3/6)",
            "servo_bias_deg": "fitted (Table 3-1 rows with set pitch 90, 60), roll and pitch",
            "servo_sd_axes_deg": "fitted (Table 3-1 rows with set pitch 90, 60), roll and pitch",
            "servo_level_sd_deg": "fitted (Table 3-1 rows with set pitch 90, 60): the error "
            "shared by a table's scans at one set angle",
            "servo_sd_deg": "not read: servo_sd_axes_deg gives the std per axis",
        },
    ),
    "thesis-assumed": _THESIS_ASSUMED,
}

# the thesis's printed fits under Fig. 3-6/3-7 (§3.2.3): model -> laser frame
_R1 = ((0.9953, 0.0001, 0.0968), (0.0022, 0.9997, -0.0229), (-0.0968, 0.0230, 0.9950))
_R2 = ((0.9912, 0.0315, 0.1283), (0.0117, 0.9462, -0.3234), (-0.1316, 0.3220, 0.9375))

#: The greenhouse fruits: the thesis's printed ``(R, T)`` and roll/pitch ("88.68° and 84.44° ...
#: 71.04° and 82.44°", §3.2.3) of fruits 1 and 2, and our placement (centre in M, mm; assumed).
GREENHOUSE_FRUITS = (
    {"R": _R1, "T": (-103.54, 72.12, 452.07), "angles_deg": (88.68, 84.44),
     "centre_mm": (420.0, 40.0, 150.0)},
    {"R": _R2, "T": (-132.79, 104.63, 488.56), "angles_deg": (71.04, 82.44),
     "centre_mm": (450.0, -40.0, 186.0)},
)  # fmt: skip
_FRUIT_LENGTH_MM = 82.0  # _ray_fruit: tip 12 + cone 70 mm, centred


@dataclass(frozen=True)
class LabCylinder:
    """The lab target and room (mm, in M). The thesis gives no size: assumed values.

    ``centre_mm``: the cylinder's centre; ``room_x``/``room_y``: the walls' planes.
    """

    radius_mm: float = 30.0
    length_mm: float = 120.0
    centre_mm: tuple[float, float, float] = (350.0, 0.0, 150.0)
    room_x: tuple[float, float] = (-1500.0, 4500.0)
    room_y: tuple[float, float] = (-2500.0, 2500.0)


class LabMeasurement(NamedTuple):
    """One scan of a Prototype I scene: what the estimator reads and the truth.

    ``points`` (N, 3) in M at the *nominal* slider heights (no-return beams dropped);
    ``ranges_mm`` (S, B) the same as ranges (NaN: no return), ``heights_mm`` (S,) nominal;
    ``segment`` (nr, nc) oracle target mask; ``image`` (nr, nc, 3) uint8 registration image;
    ``camera_M`` nominal camera centre at registration; ``set_*``/``true_*``: Table 3-1 angles
    (deg; NaN set angles in the greenhouse); ``transform``: the true model -> M map (the model's
    axis ``z``, its bottom at ``z = 0``); ``top_mm``, ``axis``: true top centre and axis.
    """

    points: np.ndarray
    segment: np.ndarray
    camera_M: np.ndarray
    set_roll_deg: float
    set_pitch_deg: float
    true_roll_deg: float
    true_pitch_deg: float
    transform: geometry.Transform
    n_beams: int
    ranges_mm: np.ndarray
    heights_mm: np.ndarray
    image: np.ndarray
    top_mm: np.ndarray
    axis: np.ndarray


# ----------------------------------------------------------------------------------------------
# ray casting (NumPy, exact)


def _ray_cylinder(o, d, c, a, r, half):
    """Nearest hit (t, normal) of rays ``o + t d`` on a closed cylinder; t = inf on a miss."""
    op = o - c
    oa, da = op @ a, d @ a
    w = op - oa[:, None] * a
    v = d - da[:, None] * a
    A, B, C = np.sum(v * v, 1), 2 * np.sum(w * v, 1), np.sum(w * w, 1) - r * r
    disc = B * B - 4 * A * C
    with np.errstate(invalid="ignore", divide="ignore"):
        t_side = (-B - np.sqrt(disc)) / (2 * A)
        ok = (disc >= 0) & (A > 0) & (t_side > 0) & (np.abs(oa + t_side * da) <= half)
        t = np.where(ok, t_side, np.inf)
        n = w + t_side[:, None] * v
        n = n / np.linalg.norm(n, axis=1, keepdims=True)
        for s in (-1.0, 1.0):
            tc = (s * half - oa) / da
            p = op + tc[:, None] * d
            rad = np.linalg.norm(p - (s * half) * a, axis=1)
            cap = np.isfinite(tc) & (tc > 0) & (rad <= r) & (tc < t)
            t = np.where(cap, tc, t)
            n = np.where(cap[:, None], s * a, n)
    return t, n


def _ray_ellipsoid(o, d, c, R, axes):
    """Nearest hit (t, normal) of rays on the ellipsoid ``c + R diag(axes) (unit sphere)``."""
    ax = np.asarray(axes, float)
    oo = ((o - c) @ R) / ax
    dd = (d @ R) / ax
    A, B, C = np.sum(dd * dd, 1), 2 * np.sum(oo * dd, 1), np.sum(oo * oo, 1) - 1.0
    disc = B * B - 4 * A * C
    with np.errstate(invalid="ignore"):
        t = (-B - np.sqrt(disc)) / (2 * A)
    ok = (disc >= 0) & (t > 0)
    t = np.where(ok, t, np.inf)
    p = oo + np.where(ok, t, 0.0)[:, None] * dd
    n = (p / ax) @ R.T
    return t, n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def _ray_frustum(o, d, c0, a, r0, r1, L):
    """Nearest hit (t, normal) of rays on a closed truncated cone: bottom centre ``c0``, axis
    ``a``, radius ``r0`` at the bottom to ``r1`` at ``L``."""
    k = (r1 - r0) / L
    op = o - c0
    oa, da = op @ a, d @ a
    w = op - oa[:, None] * a
    v = d - da[:, None] * a
    q = r0 + k * oa
    A = np.sum(v * v, 1) - k * k * da * da
    B = 2 * (np.sum(w * v, 1) - k * q * da)
    C = np.sum(w * w, 1) - q * q
    disc = B * B - 4 * A * C
    t = np.full(len(o), np.inf)
    n = np.zeros_like(o)
    with np.errstate(invalid="ignore", divide="ignore"):
        for sign in (-1.0, 1.0):
            tr = (-B + sign * np.sqrt(disc)) / (2 * A)
            sr = oa + tr * da
            ok = (disc >= 0) & (np.abs(A) > 1e-12) & (tr > 0) & (sr >= 0) & (sr <= L) & (tr < t)
            radial = w + tr[:, None] * v
            u = radial / np.linalg.norm(radial, axis=1, keepdims=True)
            nn = u - k * a
            t = np.where(ok, tr, t)
            n = np.where(ok[:, None], nn / np.linalg.norm(nn, axis=1, keepdims=True), n)
        for s_cap, r_cap, sgn in ((0.0, r0, -1.0), (L, r1, 1.0)):
            tc = (s_cap - oa) / da
            p = op + tc[:, None] * d
            ok = np.isfinite(tc) & (tc > 0) & (np.linalg.norm(p - s_cap * a, axis=1) <= r_cap)
            ok &= tc < t
            t = np.where(ok, tc, t)
            n = np.where(ok[:, None], sgn * a, n)
    return t, n


def _ray_fruit(o, d, c, R, r0=17.0, r1=23.0, L=70.0, tip=12.0):
    """A pepper-like fruit centred at ``c`` (axis ``R e_z``): a truncated cone, wider at the
    stem end (radius 17 to 23 mm over 70 mm) on a rounded tip (half ellipsoid, 12 mm): 82 mm
    long. Returns the nearest ``(t, normal)`` of the two parts."""
    a = R[:, 2]
    c0 = c - a * (L - tip) / 2  # bottom of the cone part; the fruit spans c0 - tip .. c0 + L
    t1, n1 = _ray_frustum(o, d, c0, a, r0, r1, L)
    t2, n2 = _ray_ellipsoid(o, d, c0, R, (r0, r0, tip))
    near = t2 < t1
    return np.where(near, t2, t1), np.where(near[:, None], n2, n1)


def _ray_disc(o, d, c, normal, r):
    """Nearest hit (t, normal) of rays on a flat disc (a leaf)."""
    nn = np.asarray(normal, float) / np.linalg.norm(normal)
    dn = d @ nn
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((c - o) @ nn) / dn
    p = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d
    ok = np.isfinite(t) & (t > 0) & (np.linalg.norm(p - c, axis=1) <= r)
    return np.where(ok, t, np.inf), np.broadcast_to(nn, o.shape)


def _ray_room(o, d, room_x, room_y):
    """Distance to the room's walls (rays start inside), and the normal."""
    with np.errstate(divide="ignore", invalid="ignore"):
        tx = np.where(d[:, 0] > 0, (room_x[1] - o[:, 0]) / d[:, 0], (room_x[0] - o[:, 0]) / d[:, 0])
        ty = np.where(d[:, 1] > 0, (room_y[1] - o[:, 1]) / d[:, 1], (room_y[0] - o[:, 1]) / d[:, 1])
    tx, ty = np.where(np.isfinite(tx), tx, np.inf), np.where(np.isfinite(ty), ty, np.inf)
    n = np.where((tx <= ty)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    return np.minimum(tx, ty), n


def _nearest(objects, o, d):
    """``(t, normal, k)`` of the nearest hit over ``objects`` (callables ``(o, d) -> (t, n)``);
    ``k`` is the object's index."""
    hits = [f(o, d) for f in objects]
    ts = np.stack([h[0] for h in hits])
    k = np.argmin(ts, 0)
    cols = np.arange(ts.shape[1])
    n = np.stack([np.broadcast_to(h[1], o.shape) for h in hits])[k, cols]
    return ts[k, cols], n, k


_COLOURS = {"target": (190, 35, 30), "leaf": (70, 100, 66), "room": (78, 80, 76)}


def _image(objects, kinds, cam_M, cfg):
    """Registration image (uint8 RGB) and per-pixel object index, by casting one ray per pixel
    through the ideal pinhole of eq. 3-1/3-2 (the inverse of :func:`pinhole_project`)."""
    u, v = np.meshgrid(np.arange(cfg.nc) + 0.5, np.arange(cfg.nr) + 0.5)
    d = np.stack([np.ones_like(u), (cfg.nc / 2 - u) / cfg.fc, (cfg.nr / 2 - v) / cfg.fc], -1)
    d = (d / np.linalg.norm(d, axis=-1, keepdims=True)).reshape(-1, 3)
    o = np.broadcast_to(np.asarray(cam_M, float), d.shape)
    _, _, k = _nearest(objects, o, d)
    palette = np.array([_COLOURS[kd] for kd in kinds], np.uint8)
    return palette[k].reshape(cfg.nr, cfg.nc, 3), k.reshape(cfg.nr, cfg.nc)


def _scan(objects, rig, rng, spec, noise, h_nom, step_mm):
    """The slider's slices through ``objects``: ranges (S, B, NaN = no return), true heights."""
    S = len(h_nom)
    steps = step_mm + (rig.slider_sd_mm if noise else 0.0) * rng.standard_normal(S - 1)
    h_true = h_nom[0] + np.concatenate([[0.0], np.cumsum(steps)])
    th = np.asarray(spec.angles_rad, float)
    B = len(th)
    d1 = np.stack([np.cos(th), np.sin(th), np.zeros_like(th)], 1)
    o = np.zeros((S, B, 3))
    o[..., 2] = h_true[:, None]
    o, d = o.reshape(-1, 3), np.broadcast_to(d1, (S, B, 3)).reshape(-1, 3)
    r, n, _ = _nearest(objects, o, d)
    cos = np.abs(np.sum(n * d, 1))
    if noise:
        beam_sd = (
            np.asarray(spec.sigma_mm(r), np.float64)
            if rig.beam_noise_mm is None
            else np.full(r.shape, rig.beam_noise_mm)
        )
        r = (
            r
            + rig.range_bias_mm
            + rig.incidence_bias_mm * (1 - cos)
            + np.repeat(rig.slice_sd_mm * rng.standard_normal(S), B)
            + beam_sd * rng.standard_normal(r.shape)
        )
    r = np.round(r)
    ok = (r >= spec.range_min_mm) & (r <= spec.range_max_mm) & (cos >= spec.min_incidence_cos)
    return np.where(ok, r, np.nan).reshape(S, B), h_true


def _points(ranges, angles, heights):
    th = np.asarray(angles, float)
    r = np.asarray(ranges, float)
    P = np.stack(
        [r * np.cos(th), r * np.sin(th), np.broadcast_to(np.asarray(heights)[:, None], r.shape)],
        -1,
    ).reshape(-1, 3)
    return P[np.isfinite(P).all(1)]


def _protocol(objects, kinds, centre_z, *, rng, rig, cfg, spec, noise, n_slices, step_mm):
    """§3.2.2 steps 1-3 on a scene: image with the camera at the target's centre height, slices
    from 125 mm below it. Returns ranges, nominal heights, points, image, mask, camera_M."""
    if n_slices < 2:
        raise InputError("n_slices", n_slices, "must be >= 2")
    h_nom = centre_z - 125.0 + step_mm * np.arange(n_slices)
    ranges, h_true = _scan(objects, rig, rng, spec, noise, h_nom, step_mm)
    off = np.asarray(cfg.camera_offset_mm, float)
    cam_nom = np.array([off[0], off[1], centre_z])
    cam_true = cam_nom + np.array([0.0, 0.0, h_true[0] - h_nom[0]])
    image, k = _image(objects, kinds, cam_true, cfg)
    return ranges, h_nom, _points(ranges, spec.angles_rad, h_nom), image, k == 0, cam_nom


# ----------------------------------------------------------------------------------------------
# the lab test


def lab_measurement(
    set_roll_deg: float,
    set_pitch_deg: float,
    *,
    rng: np.random.Generator,
    rig: RigProfile = RIGS["ideal"],
    cylinder: LabCylinder = LabCylinder(),
    cfg: Prototype1Config = Prototype1Config(),
    spec: LidarSpec = URG04LX_UG01,
    noise: bool = True,
    n_slices: int = 100,
    step_mm: float = 2.5,
    level_offset_deg: tuple[float, float] = (0.0, 0.0),
) -> LabMeasurement:
    """Scan the lab cylinder at one Table 3-1 setting (angles in deg, 90 = upright).

    ``noise=False`` turns every random source off (exact ranges, rounded to mm).
    ``level_offset_deg``: the manipulator's (roll, pitch) error shared by the table's scans at
    this set angle (:func:`level_offsets`), added to the true angles when ``noise``.
    """
    for name, v in (("set_roll_deg", set_roll_deg), ("set_pitch_deg", set_pitch_deg)):
        if not np.isfinite(v):
            raise InputError(name, v, "must be finite")
    bias = np.asarray(rig.servo_bias_deg, float)
    sd = servo_sd_of(rig) * (1.0 if noise else 0.0)
    lv = np.asarray(level_offset_deg, float) * (1.0 if noise else 0.0)
    true_roll = set_roll_deg + bias[0] + lv[0] + sd[0] * rng.standard_normal()
    true_pitch = set_pitch_deg + bias[1] + lv[1] + sd[1] * rng.standard_normal()
    R = np.asarray(
        geometry.matrix_from_euler(np.radians(90 - true_roll), np.radians(90 - true_pitch), 0.0),
        np.float64,
    )
    c = np.asarray(cylinder.centre_mm, float)
    a = R[:, 2]
    L = cylinder.length_mm
    T = geometry.Transform.similarity(R, 1.0, c - R @ np.array([0, 0, L / 2]))
    objects = [
        lambda o, d: _ray_cylinder(o, d, c, a, cylinder.radius_mm, L / 2),
        lambda o, d: _ray_room(o, d, cylinder.room_x, cylinder.room_y),
    ]
    ranges, h_nom, pts, image, seg, cam = _protocol(
        objects, ("target", "room"), c[2], rng=rng, rig=rig, cfg=cfg, spec=spec, noise=noise,
        n_slices=n_slices, step_mm=step_mm,
    )  # fmt: skip
    return LabMeasurement(
        pts, seg, cam, float(set_roll_deg), float(set_pitch_deg), float(true_roll),
        float(true_pitch), T, ranges.size, ranges, h_nom, image, c + a * L / 2, a,
    )  # fmt: skip


def _nearest_rotation(R) -> np.ndarray:
    U, _, Vt = np.linalg.svd(np.asarray(R, float))
    return U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt


def greenhouse_measurement(
    target: int,
    *,
    rng: np.random.Generator,
    rig: RigProfile = RIGS["ideal"],
    cfg: Prototype1Config = Prototype1Config(),
    spec: LidarSpec = URG04LX_UG01,
    noise: bool = True,
    n_leaves: int = 8,
    scene_seed: int = 0,
    n_slices: int = 100,
    step_mm: float = 2.5,
) -> LabMeasurement:
    """One greenhouse measurement of fruit ``target`` (0 or 1) of the two-fruit scene.

    Fruits at the thesis's printed rotations (:data:`GREENHOUSE_FRUITS`, orthonormalized),
    ``n_leaves`` leaves (discs, radius 35-55 mm, drawn from ``scene_seed``: the same scene for
    both fruits) 120-350 mm behind them; ``rng`` draws the sensor errors; the manipulator
    fields of ``rig`` do not apply. Set angles are NaN; ``true_*`` are the fruit's Table 3-1
    angles (eq. 3-13/3-14 of its rotation, 90 minus).
    """
    if target not in (0, 1):
        raise InputError("target", target, "expected 0 or 1 (fruit 1 or 2)")
    objects, kinds, truth = [], [], []
    order = [target, 1 - target]  # the target is object 0
    for i in order:
        f = GREENHOUSE_FRUITS[i]
        R = _nearest_rotation(f["R"])
        c = np.asarray(f["centre_mm"], float)
        objects.append(lambda o, d, c=c, R=R: _ray_fruit(o, d, c, R))
        kinds.append("target")
        truth.append((R, c))
    leaf_rng = np.random.default_rng(scene_seed)
    for _ in range(int(n_leaves)):
        c = np.array([leaf_rng.uniform(560, 780), leaf_rng.uniform(-260, 260),
                      leaf_rng.uniform(60, 280)])  # fmt: skip
        n = np.array([-1.0, 0.0, 0.0]) + leaf_rng.normal(scale=0.5, size=3)
        r = leaf_rng.uniform(35, 55)
        objects.append(lambda o, d, c=c, n=n, r=r: _ray_disc(o, d, c, n, r))
        kinds.append("leaf")
    room = LabCylinder()
    objects.append(lambda o, d: _ray_room(o, d, room.room_x, room.room_y))
    kinds.append("room")
    R, c = truth[0]
    centre_z = float(c[2])
    ranges, h_nom, pts, image, seg, cam = _protocol(
        objects, tuple(kinds), centre_z, rng=rng, rig=rig, cfg=cfg, spec=spec, noise=noise,
        n_slices=n_slices, step_mm=step_mm,
    )  # fmt: skip
    # the fruit's own frame as the model's: axis z, bottom (tip) at z = 0
    half = _FRUIT_LENGTH_MM / 2
    T = geometry.Transform.similarity(R, 1.0, c - R @ np.array([0, 0, half]))
    from ..prototype1 import axis_roll_pitch, table_angles

    tr, tp = table_angles(*axis_roll_pitch(R[:, 2]))
    return LabMeasurement(
        pts, seg, cam, np.nan, np.nan, float(tr), float(tp), T, ranges.size, ranges, h_nom,
        image, c + R[:, 2] * half, R[:, 2],
    )  # fmt: skip


def lab_test(
    *,
    seed: int,
    repeats: int = 1,
    rig: RigProfile = RIGS["ideal"],
    angles_deg: tuple[float, ...] = SET_ANGLES_DEG,
    **kw,
):
    """Table 3-1's grid (roll x pitch over ``angles_deg``): ``repeats`` tables, one scan per
    setting each (§3.2.3).

    Yields ``(repeat, LabMeasurement)``, table by table in Table 3-1's order (roll major,
    descending angles). Scan ``(repeat, roll, pitch)`` draws from its own generator, seeded by
    ``(seed, repeat, roll, pitch)``: a table does not depend on how many were drawn before it.
    The table's errors shared per set angle (``servo_level_sd_deg``) come from
    :func:`level_offsets`.
    """
    if repeats < 1:
        raise InputError("repeats", repeats, "must be >= 1")
    for k in range(int(repeats)):
        lv = level_offsets(seed, k, angles_deg, rig)
        for roll in angles_deg:
            for pitch in angles_deg:
                rng = np.random.default_rng(
                    [int(seed), 1, k, round(roll * 100), round(pitch * 100)]
                )
                off = (lv[(0, float(roll))], lv[(1, float(pitch))])
                yield k, lab_measurement(roll, pitch, rng=rng, rig=rig, level_offset_deg=off, **kw)


def lab_study(
    *,
    seed: int,
    repeats: int = 1,
    rig: RigProfile = RIGS["ideal"],
    cfg: Prototype1Config = Prototype1Config(),
    angles_deg: tuple[float, ...] = SET_ANGLES_DEG,
    noise: bool = True,
    progress=None,
):
    """Simulate and estimate Table 3-1's grid in memory: one row per measurement (a DataFrame).

    Columns: ``rig, repeat, status``, Table 3-1's (:data:`pepperjax.prototype1.TABLE_3_1_COLUMNS`,
    error = set - calculated), ``true_roll_deg, true_pitch_deg`` (the manipulator's actual pose),
    ``n_points`` (target cluster) and ``rms_mm``. A measurement that fails gets NaN angles.
    """
    import pandas as pd

    from .. import prototype1 as p1

    rows = []
    it = lab_test(seed=seed, repeats=repeats, rig=rig, angles_deg=angles_deg, cfg=cfg, noise=noise)
    for k, m in it if progress is None else progress(it):
        res = p1.estimate(m.points, m.segment, m.camera_M, cfg)
        rows.append(p1.lab_row(m.set_roll_deg, m.set_pitch_deg, res.roll_deg, res.pitch_deg,
                               rig=rig.name, repeat=k, status=str(res.status),
                               true_roll_deg=m.true_roll_deg, true_pitch_deg=m.true_pitch_deg,
                               n_points=res.n_points, rms_mm=res.rms_mm))  # fmt: skip
    return pd.DataFrame(rows)


# ----------------------------------------------------------------------------------------------
# the dataset format

#: Extrinsics rotation (x_C = -y_M, y_C = -z_M, z_C = x_M), as the other scenarios.
_R_CL = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def camera_of(cfg: Prototype1Config = Prototype1Config()):
    """The webcam as a :class:`pepperjax.camera.Camera` (no distortion, principal point at the
    image centre as eq. 3-1/3-2) and ``camera_from_lidar`` placing its centre at
    ``cfg.camera_offset_mm`` from the laser centre."""
    from ..camera import Camera

    cam = Camera(fc=(cfg.fc, cfg.fc), cc=(cfg.nc / 2, cfg.nr / 2), kc=np.zeros(5),
                 image_size=(cfg.nc, cfg.nr))  # fmt: skip
    off = np.asarray(cfg.camera_offset_mm, float)
    return cam, (_R_CL.copy(), -_R_CL @ off)


def to_measurement(
    m: LabMeasurement,
    id: str,
    *,
    metadata: dict[str, Any],
    cfg: Prototype1Config = Prototype1Config(),
    spec: LidarSpec = URG04LX_UG01,
    delta_mm: float = 10.0,
):
    """A :class:`pepperjax.io.Measurement` (with :class:`~pepperjax.io.Truth`) of a scan."""
    from .. import io

    cam, cfl = camera_of(cfg)
    off = np.asarray(cfg.camera_offset_mm, float)
    truth = io.Truth(
        cutting_point_mm=m.top_mm + delta_mm * m.axis,
        top_centre_mm=m.top_mm,
        axis=m.axis,
        fruit_id=metadata.get("fruit_id"),
        extra=dict(
            delta_mm=float(delta_mm),
            true_roll_deg=m.true_roll_deg,
            true_pitch_deg=m.true_pitch_deg,
            R=np.asarray(m.transform.R).tolist(),
            t=np.asarray(m.transform.t).tolist(),
        ),
    )
    return io.Measurement(
        id=id,
        ranges_mm=m.ranges_mm,
        angles_rad=np.asarray(spec.angles_rad, float),
        heights_mm=m.heights_mm,
        image=m.image,
        image_height_mm=float(m.camera_M[2] - off[2]),
        frames=[],
        camera=cam,
        camera_from_lidar=cfl,
        metadata=metadata,
        truth=truth,
    )


def write_dataset(
    out_dir: str | os.PathLike,
    *,
    seed: int = 0,
    repeats: int = 5,
    rig: RigProfile | str = "thesis",
    angles_deg: Sequence[float] = SET_ANGLES_DEG,
    n_greenhouse: int = 1,
    cfg: Prototype1Config = Prototype1Config(),
    progress: bool = False,
) -> dict[str, Any]:
    """Write Prototype I's scenario: ``repeats`` Table 3-1 grids of the lab cylinder
    (``p1-lab-k<repeat>-r<roll>-p<pitch>``) and ``n_greenhouse`` two-fruit scenes
    (``p1-gh-<scene>-f<fruit>``).

    Metadata: ``scenario`` (``prototype1_lab`` / ``prototype1_greenhouse``), ``rig``,
    ``set_roll_deg``, ``set_pitch_deg``, ``repeat`` (lab), ``scene``, ``fruit`` (greenhouse),
    ``target_model`` (``cylinder`` / ``cone``: the model the thesis fitted to that test).
    Returns a summary (``n_written``, ``n_failed``, ``seconds``, ``out_dir``).
    """
    from tqdm.auto import tqdm

    from .. import io

    if isinstance(rig, str):
        if rig not in RIGS:
            raise InputError("rig", rig, f"expected one of {sorted(RIGS)}")
        rig = RIGS[rig]
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise InputError("seed", seed, "expected an integer >= 0")
    if int(n_greenhouse) < 0:
        raise InputError("n_greenhouse", n_greenhouse, "must be >= 0")
    t0 = time.perf_counter()
    out = Path(out_dir)
    writer = io.DatasetWriter(out)
    base = dict(rig=rig.name, seed=int(seed), lidar=URG04LX_UG01.name,
                prototype="pepperjax.sim prototype I")  # fmt: skip
    jobs: list[tuple[str, Any, dict]] = []
    for k, m in lab_test(seed=seed, repeats=repeats, rig=rig, angles_deg=tuple(angles_deg),
                         cfg=cfg):  # fmt: skip
        mid = f"p1-lab-k{k}-r{m.set_roll_deg:g}-p{m.set_pitch_deg:g}"
        jobs.append((mid, m, dict(base, scenario="prototype1_lab", target_model="cylinder",
                                  set_roll_deg=m.set_roll_deg, set_pitch_deg=m.set_pitch_deg,
                                  repeat=k, fruit_id="cylinder")))  # fmt: skip
    for s in range(int(n_greenhouse)):
        for f in (0, 1):
            rng = np.random.default_rng([int(seed), 2, s, f])
            m = greenhouse_measurement(
                f, rng=rng, rig=rig, cfg=cfg, scene_seed=int(seed) * 1000 + s
            )
            jobs.append(
                (
                    f"p1-gh-{s}-f{f + 1}",
                    m,
                    dict(
                        base,
                        scenario="prototype1_greenhouse",
                        target_model="cone",
                        scene=s,
                        fruit=f + 1,
                        fruit_id=f"fruit{f + 1}",
                    ),
                )
            )
    n_ok, failed = 0, []
    for i, (mid, m, md) in enumerate(tqdm(jobs, disable=not progress, desc="prototype1")):
        try:
            writer.write(
                to_measurement(m, mid, metadata=md, cfg=cfg),
                start_time_ns=1_700_000_000_000_000_000 + i * 60_000_000_000,
            )
            n_ok += 1
        except Exception as e:  # one bad measurement never kills the run
            failed.append(dict(id=mid, status=f"error: {type(e).__name__}: {e}"))
    size = sum(p.stat().st_size for p in out.glob("*.mcap"))
    return dict(out_dir=str(out), n_written=n_ok, n_failed=len(failed), failed=failed,
                bytes=int(size), seconds=round(time.perf_counter() - t0, 2))  # fmt: skip


def simulate_settings(cfg: Any) -> dict[str, Any]:
    """``pepperjax simulate prototype1``: checked keyword arguments of :func:`write_dataset`
    from a plain mapping of the composed ``simulate`` config (``seed``, ``n_fruits`` =
    greenhouse scenes, ``progress``; ``scenario.repeats``, ``scenario.set_angles_deg``,
    ``scenario.rig``, ``scenario.n_fruits``), plus ``scenario`` and ``out_dir``. A wrong value
    raises :class:`~pepperjax.ConfigError` naming the key."""
    from .._errors import ConfigError

    scen = dict(cfg.get("scenario") or {})
    out_dir = cfg.get("out_dir")
    if not isinstance(out_dir, str) or not out_dir or out_dir == "???":
        raise ConfigError("out_dir", out_dir, "expected a folder path")

    def integer(key, v, lo):
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise ConfigError(key, v, f"expected an integer >= {lo}")
        return v

    n, key = cfg.get("n_fruits"), "n_fruits"
    if n is None:
        n, key = scen.get("n_fruits", 1), "scenario.n_fruits"
    rig = scen.get("rig") or "thesis"
    if rig not in RIGS:
        raise ConfigError("scenario.rig", rig, f"expected one of {sorted(RIGS)}")
    if scen.get("lidar", URG04LX_UG01.name) != URG04LX_UG01.name:
        raise ConfigError("scenario.lidar", scen.get("lidar"), "Prototype I had the URG-04LX-UG01")
    angles = scen.get("set_angles_deg") or list(SET_ANGLES_DEG)
    try:
        angles = tuple(float(a) for a in angles)
    except (TypeError, ValueError):
        raise ConfigError("scenario.set_angles_deg", angles, "expected numbers") from None
    if not all(0.0 <= a <= 180.0 for a in angles):
        raise ConfigError("scenario.set_angles_deg", angles, "expected angles in [0, 180] deg")
    repeats = scen.get("repeats")
    return dict(
        scenario="prototype1",
        out_dir=out_dir,
        seed=integer("seed", cfg.get("seed", 0), 0),
        repeats=integer("scenario.repeats", 5 if repeats is None else repeats, 1),
        rig=rig,
        angles_deg=angles,
        n_greenhouse=integer(key, n, 0),
        progress=bool(cfg.get("progress", True)),
    )
