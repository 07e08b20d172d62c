"""Prototype I's pose estimation (thesis §3.2.2): pinhole projection, DBSCAN, SVD model fit.

Steps, for one measurement (a LIDAR cloud in M and the target's image segment):

1. DBSCAN on the *whole* cloud (``eps = 15`` mm, ``minPts = 10``, §3.2.2; scikit-learn's
   :class:`~sklearn.cluster.DBSCAN`).
2. Every cluster forward-projected into the image with the ideal pinhole of eq. 3-1/3-2
   (:func:`pepperjax.camera.pinhole_project`); the cluster with most points inside the target
   segment is the target (§3.2.2 "the cluster with the most point within the area of the target
   segment").
3. A rigid fit of the model to the cluster, ``B = R A + t`` (eq. 3-3), with the SVD step of
   eq. 3-4..3-11 (:func:`pepperjax.geometry.kabsch`).
4. The pose as a :class:`~pepperjax.geometry.Transform`, roll/pitch (eq. 3-13/3-14) and the
   stem point of eq. 3-12 (:mod:`pepperjax.stem`).

Correspondences. Eq. 3-7 sums over pairs ``(P_A^i, P_B^i)`` of the model and the target, but the
thesis does not say how the pairs were formed (a LIDAR cloud and a sampled model have different
sizes and no common ordering). We use ICP (Besl & McKay 1992): pair every target point with the
closest sample of the model surface (a SciPy :class:`~scipy.spatial.cKDTree` built once over the
model samples), solve eq. 3-7..3-11 on those pairs, and repeat from the new pose until the RMS
distance stops improving. It is the one standard way to run an SVD fit without known pairs, needs
no extra parameters beyond a start pose, and with exact pairs reduces to a single SVD step.
Its weakness (a local minimum from a far start, every outlier paired) is what led the thesis
to CPD in Prototype II (§3.3.2); :func:`fit_cpd` offers CPD rigid (:func:`pepperjax.cpd.register`)
on the same cluster as that improvement.

Frames. M: ``x`` forward, ``y`` left, ``z`` up (mm; the scanner at slider home at the origin).
The camera's own frame for eq. 3-1/3-2 has the same axis directions, centred at the camera.

Angles. A cylinder's spin about its own axis is not observable, and the Euler angles of a fitted
``R`` mix that spin into roll and pitch. :func:`axis_roll_pitch` reports the roll and pitch of the
spin-free rotation (yaw 0, eq. 3-15 ignored as in §3.2.3) carrying the model axis onto the fitted
axis; Table 3-1 prints ``90 deg`` minus these (:func:`table_angles`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from jaxtyping import Array, Float

from . import camera as _camera
from . import geometry, stem
from ._errors import InputError
from ._status import Status
from .models import TruncatedCone

__all__ = [
    "GREENHOUSE_MODEL",
    "TABLE_3_1_COLUMNS",
    "THESIS_DBSCAN_TIMING",
    "ICPResult",
    "Prototype1Config",
    "Prototype1Result",
    "axis_roll_pitch",
    "cluster_in_segment",
    "config_from_mapping",
    "crop",
    "dbscan_labels",
    "estimate",
    "estimate_dataset",
    "estimate_measurement",
    "fit_cpd",
    "icp",
    "initial_pose",
    "lab_row",
    "mean_abs_error_per_angle",
    "model_samples",
    "points_of",
    "run_configured",
    "table_3_1",
    "table_angles",
    "thesis_table_3_1",
    "time_dbscan",
]


@dataclass(frozen=True)
class Prototype1Config:
    """Constants of Prototype I's estimator (mm, px).

    Parameters
    ----------
    eps_mm, min_pts : float, int
        DBSCAN coefficients, §3.2.2 (15 and 10).
    nc, nr, fc : int, int, float
        Image columns, rows and focal length (px) for eq. 3-1/3-2. The thesis names a "CMOS USB
        webcam" without its resolution or focal length: 640 x 480 and 600 px are assumed.
    camera_offset_mm : (3,) float
        Camera centre minus the laser centre in M at one slider position (§3.2.1: approx. 65 mm
        vertical and 5 mm horizontal distance).
    model_radius_mm, model_length_mm : float
        The model's bottom radius and length: the lab's cylinder (a
        :class:`~pepperjax.models.TruncatedCone` with equal radii).
    model_top_radius_mm : float or None
        The model's top radius (None: ``model_radius_mm``, a cylinder). The greenhouse model of
        §3.2.3, "a half of truncated cone surface with 80mm height and 50 and 30mm top and
        bottom diameter", is :data:`GREENHOUSE_MODEL`.
    caps : bool
        Add both end discs, whole, to the model samples (the lab's closed cylinder).
    n_angle, n_height : int
        Model surface samples (visible half) on (angle, height).
    registration : {"icp", "cpd"}
        The thesis's SVD fit (with ICP pairs) or CPD rigid, the improvement of Prototype II.
    icp_max_iter, icp_tol_mm : int, float
        ICP stops after ``icp_max_iter`` steps or when the RMS improves by less than ``icp_tol_mm``.
    delta_mm : float
        Distance from the top of the model to the cutting point (eq. 3-12's ``delta``).
    """

    eps_mm: float = 15.0
    min_pts: int = 10
    nc: int = 640
    nr: int = 480
    fc: float = 600.0
    camera_offset_mm: tuple[float, float, float] = (5.0, 0.0, 65.0)
    model_radius_mm: float = 30.0
    model_length_mm: float = 120.0
    model_top_radius_mm: float | None = None
    caps: bool = True
    n_angle: int = 80
    n_height: int = 120
    registration: str = "icp"
    icp_max_iter: int = 200
    icp_tol_mm: float = 1e-6
    delta_mm: float = 10.0
    sources: dict[str, str] = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self):
        if self.registration not in ("icp", "cpd"):
            raise InputError("registration", self.registration, "expected icp or cpd")
        for name in ("eps_mm", "fc", "model_radius_mm", "model_length_mm"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v > 0):
                raise InputError(name, v, "must be a positive finite number")
        top = self.model_top_radius_mm
        if top is not None and not (np.isfinite(float(top)) and float(top) > 0):
            raise InputError("model_top_radius_mm", top, "must be a positive finite number or None")
        for name in ("min_pts", "nc", "nr", "n_angle", "n_height", "icp_max_iter"):
            if int(getattr(self, name)) < 1:
                raise InputError(name, getattr(self, name), "must be >= 1")

    @property
    def model(self) -> TruncatedCone:
        """The model in F (axis ``z`` from 0 to ``length``, visible half ``x <= 0``)."""
        top = self.model_top_radius_mm
        r_top = self.model_radius_mm if top is None else top
        return TruncatedCone(self.model_radius_mm, r_top, self.model_length_mm)


class ICPResult(NamedTuple):
    """An SVD fit with ICP pairs: the model -> target map, its RMS pair distance, its steps."""

    transform: geometry.Transform
    rms_mm: float
    n_iter: int
    converged: bool


class Prototype1Result(NamedTuple):
    """One measurement's estimate (angles in degrees, eq. 3-13/3-14, yaw 0; see module doc)."""

    status: Status
    transform: geometry.Transform | None
    roll_deg: float
    pitch_deg: float
    stem_mm: np.ndarray
    n_points: int
    n_clusters: int
    rms_mm: float


# ----------------------------------------------------------------------------------------------
# steps


def dbscan_labels(points: np.ndarray, eps_mm: float = 15.0, min_pts: int = 10) -> np.ndarray:
    """DBSCAN cluster labels of a cloud (-1 noise), §3.2.2 step 4 (scikit-learn).

    scikit-learn's ``min_samples`` counts the point itself, as MATLAB's ``dbscan`` ``minpts``.
    """
    from sklearn.cluster import DBSCAN

    pts = np.asarray(points, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError("points", pts, f"expected shape (N, 3), got {pts.shape}")
    if len(pts) == 0:
        return np.zeros(0, int)
    return DBSCAN(eps=float(eps_mm), min_samples=int(min_pts)).fit_predict(pts)


def cluster_in_segment(
    points: np.ndarray,
    labels: np.ndarray,
    segment: np.ndarray,
    camera_M: np.ndarray,
    *,
    fc: float,
) -> tuple[int, int]:
    """The cluster with most points inside the target segment (§3.2.2 step 5).

    Parameters
    ----------
    points : (N, 3) cloud in M; labels : (N,) DBSCAN labels (-1 noise, never chosen).
    segment : (nr, nc) bool image mask of the target.
    camera_M : (3,) camera centre in M when the image was taken.
    fc : focal length (px) of eq. 3-1/3-2.

    Returns
    -------
    (label, count) : the chosen label (-1 when no cluster projects into the segment).
    """
    seg = np.asarray(segment, bool)
    nr, nc = seg.shape
    P = np.asarray(points, np.float64) - camera_M
    n_pad = 1 << int(np.ceil(np.log2(max(len(P), 1))))  # one compile per size class
    P_pad = np.concatenate([P, np.ones((n_pad - len(P), 3))])
    px = np.asarray(_camera.pinhole_project(P_pad, nc, nr, fc))[: len(P)]
    front = np.asarray(points)[:, 0] > camera_M[0]  # eq. 3-1/3-2 mirror points behind
    col, row = np.floor(px[:, 0]), np.floor(px[:, 1])
    ok = front & np.isfinite(px).all(1) & (col >= 0) & (col < nc) & (row >= 0) & (row < nr)
    inside = np.zeros(len(px), bool)
    inside[ok] = seg[row[ok].astype(int), col[ok].astype(int)]
    best, best_n = -1, 0
    for lab in np.unique(labels[labels >= 0]):
        n = int(np.sum(inside & (labels == lab)))
        if n > best_n:
            best, best_n = int(lab), n
    return best, best_n


def model_samples(cfg: Prototype1Config) -> np.ndarray:
    """Model surface samples in F: the visible half of the cylinder's side
    (:meth:`~pepperjax.models.TruncatedCone.grid_polar`) and both end discs, whole (a pitched
    cylinder shows the laser one of its ends, back half included; without them ICP pulls the
    side onto the end points and biases pitch)."""
    side, _ = cfg.model.grid_polar(cfg.n_angle, cfg.n_height)
    if not cfg.caps:
        return np.asarray(side, np.float64)
    m = cfg.model
    caps = []
    for r, z in ((float(m.r_bottom), 0.0), (float(m.r_top), cfg.model_length_mm)):
        rr, pp = np.meshgrid(
            np.linspace(0, r, 9), np.linspace(0, 2 * np.pi, 2 * cfg.n_angle), indexing="ij"
        )
        caps.append(np.stack([-rr * np.sin(pp), rr * np.cos(pp), np.full_like(rr, z)], -1))
    return np.concatenate([np.asarray(side, np.float64), *(c.reshape(-1, 3) for c in caps)])


def initial_pose(model: np.ndarray, target: np.ndarray) -> geometry.Transform:
    """Start pose for ICP: the model axis ``z`` on the target's first principal axis (pointing
    up, spin-free as :func:`axis_roll_pitch`), centroids aligned (eq. 3-5/3-6)."""
    B = np.asarray(target, np.float64)
    _, _, Vt = np.linalg.svd(B - B.mean(0), full_matrices=False)
    a = Vt[0] if Vt[0, 2] >= 0 else -Vt[0]
    roll, pitch = axis_roll_pitch(a)
    R = np.asarray(geometry.matrix_from_euler(np.radians(roll), np.radians(pitch), 0.0), float)
    return geometry.Transform.similarity(R, 1.0, B.mean(0) - R @ np.asarray(model).mean(0))


def icp(
    model: np.ndarray,
    target: np.ndarray,
    init: geometry.Transform | None = None,
    *,
    max_iter: int = 200,
    tol_mm: float = 1e-6,
) -> ICPResult:
    """Rigid fit ``target ~ R model + t`` by ICP with the SVD step of eq. 3-4..3-11.

    Each step carries the target into F with the current inverse, pairs every target point with
    its closest model sample (``cKDTree`` over ``model``, built once), and solves eq. 3-7..3-11
    on the pairs (:func:`pepperjax.geometry.kabsch`, model as ``A``, target as ``B``).

    Parameters
    ----------
    model : (M, 3) model surface samples in F; target : (N, 3) measured points in M.
    init : Transform, optional
        Start pose; default :func:`initial_pose` (principal axis, centroids aligned).
    max_iter, tol_mm : stopping rule on the RMS pair distance.
    """
    from scipy.spatial import cKDTree

    A = np.asarray(model, np.float64)
    B = np.asarray(target, np.float64)
    for name, x in (("model", A), ("target", B)):
        if x.ndim != 2 or x.shape[1] != 3 or len(x) < 3:
            raise InputError(name, x, f"expected shape (N >= 3, 3), got {x.shape}")
        if not np.all(np.isfinite(x)):
            raise InputError(name, x, "must be finite")
    init = initial_pose(A, B) if init is None else init
    R, t = np.asarray(init.R, np.float64), np.asarray(init.t, np.float64)
    tree = cKDTree(A)
    # pad the pairs to a power of two (masked) so that the SVD step compiles once per size class
    n_pad = 1 << int(np.ceil(np.log2(len(B))))
    Bp = np.concatenate([B, np.zeros((n_pad - len(B), 3))])
    mask = np.arange(n_pad) < len(B)
    rms_old, converged, n_iter = np.inf, False, 0
    for n_iter in range(1, int(max_iter) + 1):  # noqa: B007 (read after the loop)
        dist, idx = tree.query((B - t) @ R)  # target in F: R^T (b - t)
        rms = float(np.sqrt(np.mean(dist**2)))
        Ap = np.concatenate([A[idx], np.zeros((n_pad - len(B), 3))])
        Rn, tn = geometry.kabsch(Ap, Bp, mask)  # eq. 3-7..3-11 on the pairs
        R, t = np.asarray(Rn, np.float64), np.asarray(tn, np.float64)
        if rms_old - rms < tol_mm:
            converged = True
            break
        rms_old = rms
    dist, _ = tree.query((B - t) @ R)
    T = geometry.Transform.similarity(R, 1.0, t)
    return ICPResult(T, float(np.sqrt(np.mean(dist**2))), n_iter, converged)


@functools.cache
def _unit_scale_rigid():
    """A CPD M-step: rigid with the scale held at 1 (``x ~ R y + t``; CPD's Fig. 2 with
    ``s = 1``: ``sigma2 = (xPx - 2 tr(S C) + tr(YPY)) / (Np D)``)."""
    import jax.numpy as jnp

    from .cpd import MStep
    from .cpd._methods import MStepParams

    class RigidUnitScale(MStep):
        name = "rigid-unit-scale"
        min_points = 3
        min_rank = 2

        def __call__(self, mo):
            U, S, Vt = jnp.linalg.svd(mo.A)
            d = jnp.sign(jnp.linalg.det(U @ Vt))
            d = jnp.where(d == 0, 1.0, d)
            C = jnp.stack([jnp.ones_like(d), jnp.ones_like(d), d])
            R = (U * C[None, :]) @ Vt
            t = mo.mu_x - R @ mo.mu_y
            sigma2 = (mo.xPx - 2 * jnp.sum(S * C) + jnp.trace(mo.YPY)) / (3.0 * mo.Np)
            return MStepParams(R=R, s=jnp.ones((), R.dtype), t=t, B=R), sigma2

    return RigidUnitScale()


def fit_cpd(model: np.ndarray, target: np.ndarray, *, scale: bool = True, **kw: Any) -> ICPResult:
    """CPD rigid (with scale, as Prototype II's §3.3.2) on the same cluster
    (:func:`pepperjax.cpd.register`); the RMS is to the closest model sample.

    ``scale=False``: the scale held at 1 (an M-step without it, EM in mm: ``normalize=False``,
    since CPD's own normalization scales each set by its own radius)."""
    from scipy.spatial import cKDTree

    from . import cpd

    method: Any = "rigid"
    if not scale:
        method = _unit_scale_rigid()
        kw.setdefault("normalize", False)
    res = cpd.register(np.asarray(target, np.float32), np.asarray(model, np.float32), method, **kw)
    T = res.transform
    A = np.asarray(T.A, np.float64)
    t = np.asarray(T.t, np.float64)
    dist, _ = cKDTree(model).query(np.linalg.solve(A, (np.asarray(target) - t).T).T)
    ok = Status.from_solver(int(res.status)) == Status.OK
    return ICPResult(T, float(np.sqrt(np.mean(dist**2))), int(res.n_iter), ok)


def axis_roll_pitch(axis: Float[Array, " 3"] | np.ndarray) -> tuple[float, float]:
    """Roll and pitch (deg) of the spin-free rotation ``Ry(pitch) Rx(roll)`` with ``R e_z = axis``.

    ``R e_z = (cos(roll) sin(pitch), -sin(roll), cos(roll) cos(pitch))``, so
    ``roll = -asin(a_y)``, ``pitch = atan2(a_x, a_z)``; these equal eq. 3-13/3-14 of that ``R``.
    """
    a = np.asarray(axis, np.float64)
    a = a / np.linalg.norm(a)
    return float(np.degrees(-np.arcsin(np.clip(a[1], -1, 1)))), float(
        np.degrees(np.arctan2(a[0], a[2]))
    )


def table_angles(roll_deg: Any, pitch_deg: Any) -> tuple[Any, Any]:
    """Table 3-1's angles: ``90 deg`` minus eq. 3-13/3-14's (90 = an upright cylinder).

    Check on the thesis's own numbers: ``R_1`` printed under Fig. 3-6 has eq. 3-13 roll
    ``atan2(0.0230, 0.9950) = 1.32 deg`` and eq. 3-14 pitch 5.56 deg; §3.2.3 reports
    "88.68° and 84.44° for roll and pitch angles of the fruit 1".
    """
    return 90.0 - np.asarray(roll_deg), 90.0 - np.asarray(pitch_deg)


# ----------------------------------------------------------------------------------------------
# the pipeline


def _failed(status: Status, n: int, k: int) -> Prototype1Result:
    return Prototype1Result(status, None, np.nan, np.nan, np.full(3, np.nan), n, k, np.nan)


def estimate(
    points: np.ndarray,
    segment: np.ndarray,
    camera_M: np.ndarray,
    cfg: Prototype1Config = Prototype1Config(),
) -> Prototype1Result:
    """Prototype I on one measurement (§3.2.2 steps 4-6 and eq. 3-12..3-14).

    Parameters
    ----------
    points : (N, 3) LIDAR cloud in M (mm), NaN rows (no return) dropped.
    segment : (nr, nc) bool target mask of the registration image.
    camera_M : (3,) camera centre in M at registration.
    cfg : the estimator's constants.

    Returns
    -------
    Prototype1Result; ``status`` ``no_points`` / ``no_target`` / ``fit_failed`` instead of
    raising on an empty cloud, no cluster in the segment or a non-finite fit.
    """
    pts = np.asarray(points, np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError("points", pts, f"expected shape (N, 3), got {pts.shape}")
    pts = pts[np.isfinite(pts).all(1)]
    if len(pts) < cfg.min_pts:
        return _failed(Status.NO_POINTS, len(pts), 0)
    labels = dbscan_labels(pts, cfg.eps_mm, cfg.min_pts)
    n_clusters = int(labels.max() + 1) if len(labels) else 0
    lab, _ = cluster_in_segment(pts, labels, segment, np.asarray(camera_M, float), fc=cfg.fc)
    if lab < 0:
        return _failed(Status.NO_TARGET, len(pts), n_clusters)
    target = pts[labels == lab]
    A = model_samples(cfg)
    if cfg.registration == "icp":
        fit = icp(A, target, max_iter=cfg.icp_max_iter, tol_mm=cfg.icp_tol_mm)
    else:
        fit = fit_cpd(A, target)
    if not np.all(np.isfinite(np.asarray(fit.transform.A))):
        return _failed(Status.FIT_FAILED, len(target), n_clusters)
    model = cfg.model
    roll, pitch = axis_roll_pitch(stem.fruit_axis(fit.transform, model))
    s = np.asarray(stem.cutting_point(fit.transform, model, cfg.delta_mm))  # eq. 3-12
    # like CPD's MAX_ITER, an ICP that ran out of steps still has a usable pose
    return Prototype1Result(
        Status.OK, fit.transform, roll, pitch, s, len(target), n_clusters, fit.rms_mm
    )


# ----------------------------------------------------------------------------------------------
# thesis data and study helpers

#: Table 3-1's columns (set, calculated and error = set - calculated, deg).
TABLE_3_1_COLUMNS = (
    "set_roll_deg", "set_pitch_deg", "calc_roll_deg", "calc_pitch_deg",
    "err_roll_deg", "err_pitch_deg",
)  # fmt: skip

#: §3.2.4's DBSCAN timing (MATLAB R2013b): points and seconds, uncropped and cropped.
THESIS_DBSCAN_TIMING = ((68_200, 654.83), (6_422, 4.61))


def thesis_table_3_1():
    """Table 3-1 (laboratory test of Prototype I) as a DataFrame with :data:`TABLE_3_1_COLUMNS`.

    As printed: row (90, 60) gives calculated pitch 80.67 (the row above's value) with error
    -4.06, which implies 64.06; the error column is the one consistent with the text's summary.
    """
    from importlib import resources

    import pandas as pd

    with resources.files("pepperjax").joinpath("data", "table_3_1_prototype1_lab.csv").open() as f:
        return pd.read_csv(f)


def crop(
    points: np.ndarray,
    *,
    d_min_mm: float = 100.0,
    d_max_mm: float = 500.0,
    side_mm: float = 200.0,
) -> np.ndarray:
    """Points inside the harvesting area in front of the scanner (``d_min < x < d_max``,
    ``|y| < side``), the thesis code's ``d_min``/``d_max``/``side_lim``: the cropping that took
    §3.2.4's DBSCAN from 68,200 to 6,422 points."""
    p = np.asarray(points)
    keep = (p[:, 0] > d_min_mm) & (p[:, 0] < d_max_mm) & (np.abs(p[:, 1]) < side_mm)
    return p[keep]


def time_dbscan(points: np.ndarray, cfg: Prototype1Config = Prototype1Config()) -> float:
    """Wall-clock seconds of :func:`dbscan_labels` on ``points`` (one run)."""
    import time

    t0 = time.perf_counter()
    dbscan_labels(points, cfg.eps_mm, cfg.min_pts)
    return time.perf_counter() - t0


def table_3_1(rows):
    """Our Table 3-1: the mean over repeats per set (roll, pitch), thesis columns and order."""
    cols = list(TABLE_3_1_COLUMNS)
    g = rows.groupby(["set_roll_deg", "set_pitch_deg"], sort=False)[cols[2:]].mean()
    return g.reset_index()[cols]


def mean_abs_error_per_angle(rows):
    """Mean absolute error (deg) per set angle value and axis: rows ``roll``/``pitch``,
    columns the set angles (over every measurement with that set angle)."""
    import pandas as pd

    out = {}
    for axis in ("roll", "pitch"):
        err = rows[f"err_{axis}_deg"].abs()
        out[axis] = err.groupby(rows[f"set_{axis}_deg"]).mean()
    return pd.DataFrame(out).T.sort_index(axis=1, ascending=False)


def mae_sampling_range(rows, *, n_draws: int = 2000, seed: int = 0, q=(0.05, 0.95)):
    """Range of the per-angle mean absolute error of a *one-scan-per-setting* table, as
    Table 3-1 is: ``n_draws`` times, one repeat per (set roll, set pitch) drawn from ``rows``.

    Returns ``(low, high)`` DataFrames shaped like :func:`mean_abs_error_per_angle`.
    """
    rng = np.random.default_rng(seed)
    groups = [g.index.to_numpy() for _, g in rows.groupby(["set_roll_deg", "set_pitch_deg"])]
    draws = []
    for _ in range(int(n_draws)):
        pick = [rng.choice(ix) for ix in groups]
        draws.append(mean_abs_error_per_angle(rows.loc[pick]).to_numpy())
    d = np.stack(draws)
    ref = mean_abs_error_per_angle(rows)
    lo, hi = (ref.copy(), ref.copy())
    lo[:], hi[:] = np.quantile(d, q[0], axis=0), np.quantile(d, q[1], axis=0)
    return lo, hi


def lab_row(
    set_roll_deg: float, set_pitch_deg: float, roll_deg: float, pitch_deg: float, **extra: Any
) -> dict[str, Any]:
    """One row of a Table 3-1-like table from eq. 3-13/3-14 angles (deg): set, calculated
    (:func:`table_angles`) and error = set - calculated, plus ``extra`` columns."""
    calc_roll, calc_pitch = (float(v) for v in table_angles(roll_deg, pitch_deg))
    return {
        **{k: v for k, v in extra.items() if k in ("rig", "repeat", "status")},
        "set_roll_deg": float(set_roll_deg), "set_pitch_deg": float(set_pitch_deg),
        "calc_roll_deg": calc_roll, "calc_pitch_deg": calc_pitch,
        "err_roll_deg": float(set_roll_deg) - calc_roll,
        "err_pitch_deg": float(set_pitch_deg) - calc_pitch,
        **{k: v for k, v in extra.items() if k not in ("rig", "repeat", "status")},
    }  # fmt: skip


# ----------------------------------------------------------------------------------------------
# the pipeline option on a dataset (pepperjax.io measurements)

#: §3.2.3's greenhouse model: "a half of truncated cone surface with 80mm height and 50 and 30mm
#: top and bottom diameter respectively" (no end discs).
GREENHOUSE_MODEL = Prototype1Config(
    model_radius_mm=15.0, model_top_radius_mm=25.0, model_length_mm=80.0, caps=False
)

_MODEL_KEYS = ("model_radius_mm", "model_top_radius_mm", "model_length_mm", "caps")


def config_from_mapping(values: Any) -> dict[str, Prototype1Config]:
    """The ``pipeline=prototype1`` option (a plain mapping) as one estimator config per target
    model: ``{"cylinder": ..., "cone": ...}``.

    Keys: :class:`Prototype1Config`'s fields except the model's (``name`` ignored), plus
    ``cylinder`` / ``cone`` mappings of model fields overriding the lab cylinder's and
    :data:`GREENHOUSE_MODEL`'s. An unknown key raises :class:`~pepperjax.InputError` naming it.
    """
    import dataclasses

    d = dict(values or {})
    d.pop("name", None)
    models = {
        "cylinder": dict(d.pop("cylinder", None) or {}),
        "cone": dict(d.pop("cone", None) or {}),
    }
    known = {f.name for f in dataclasses.fields(Prototype1Config)} - {"sources", *_MODEL_KEYS}
    for k in d:
        if k not in known:
            raise InputError(f"pipeline.{k}", d[k], f"unknown key; known: {sorted(known)}")
    if "camera_offset_mm" in d:
        d["camera_offset_mm"] = tuple(float(v) for v in d["camera_offset_mm"])
    base = {"cylinder": Prototype1Config(), "cone": GREENHOUSE_MODEL}
    out = {}
    for name, over in models.items():
        for k in over:
            if k not in _MODEL_KEYS:
                raise InputError(f"pipeline.{name}.{k}", over[k], f"known: {list(_MODEL_KEYS)}")
        out[name] = dataclasses.replace(base[name], **d, **over)
    return out


def points_of(m: Any) -> np.ndarray:
    """The cloud of a :class:`pepperjax.io.Measurement` in M: ``(r cos theta, r sin theta, h)``
    per beam and slice, no-return beams dropped."""
    r = np.asarray(m.ranges_mm, np.float64)
    th = np.asarray(m.angles_rad, np.float64)
    h = np.broadcast_to(np.asarray(m.heights_mm, np.float64)[:, None], r.shape)
    P = np.stack([r * np.cos(th), r * np.sin(th), h], -1).reshape(-1, 3)
    return P[np.isfinite(P).all(1)]


def _camera_centre(m: Any) -> np.ndarray:
    """Camera centre in M at registration: ``P_C = R (P_M - (0, 0, h)) + t = 0``."""
    R, t = (np.asarray(v, np.float64) for v in m.camera_from_lidar)
    return np.array([0.0, 0.0, float(m.image_height_mm)]) - R.T @ t


def estimate_measurement(
    m: Any, cfgs: dict[str, Prototype1Config] | None = None, *, target_model: str | None = None
) -> Any:
    """Prototype I on one :class:`pepperjax.io.Measurement` -> a
    :class:`pepperjax.pipeline.PoseEstimate` (method ``prototype1-icp`` / ``prototype1-cpd``).

    §3.2.2 step 2, the target segment, is the image's detected segment
    (:func:`pepperjax.vision.select_target`) whose centroid row is nearest the centre row (the
    camera was moved until the target was centred). The image's size and ``camera.fc[0]`` replace
    ``nc``, ``nr``, ``fc`` of the config. The model: ``target_model`` or the measurement's
    ``metadata["target_model"]`` (``cylinder`` in the lab test, ``cone`` otherwise). Angles in rad
    (eq. 3-13..3-15 of the spin-free rotation, yaw 0). Never raises on a bad measurement: the
    status says what went wrong.
    """
    import dataclasses
    import time
    import traceback

    from . import vision
    from .pipeline import PoseEstimate

    cfgs = cfgs or config_from_mapping({})
    kind = target_model or str((m.metadata or {}).get("target_model", "cone"))
    if kind not in cfgs:
        raise InputError("target_model", kind, f"expected one of {sorted(cfgs)}")
    cfg = cfgs[kind]
    method = f"prototype1-{cfg.registration}"
    t0 = time.perf_counter()
    try:
        img = np.asarray(m.image)
        cfg = dataclasses.replace(cfg, nc=img.shape[1], nr=img.shape[0],
                                  fc=float(np.asarray(m.camera.fc)[0]))  # fmt: skip
        tgt = vision.select_target(img, m.camera, centre_row=img.shape[0] / 2)
        if tgt is None:
            return PoseEstimate(m.id, method, Status.NO_TARGET, reason="no segment in the image")
        pts = points_of(m)
        t1 = time.perf_counter()
        res = estimate(pts, tgt.mask, _camera_centre(m), cfg)
        timings = {"segment": t1 - t0, "estimate": time.perf_counter() - t1}
        if res.status != Status.OK:
            return PoseEstimate(m.id, method, res.status, reason=f"prototype1: {res.status}",
                                n_points=len(pts), n_segment=int(tgt.area),
                                n_clusters=res.n_clusters, timings_s=timings)  # fmt: skip
        model = cfg.model
        axis = np.asarray(stem.fruit_axis(res.transform, model), float)
        top = np.asarray(stem.transformed_top(res.transform, model), float)
        fit = ICPResult(res.transform, res.rms_mm, 0, True)
        return PoseEstimate(
            m.id, method, Status.OK, result=fit, cutting_point=np.asarray(res.stem_mm, float),
            top_centre=top, axis=axis, roll=float(np.radians(res.roll_deg)),
            pitch=float(np.radians(res.pitch_deg)), yaw=0.0, n_points=len(pts),
            n_segment=int(tgt.area), n_clusters=res.n_clusters, n_cluster=res.n_points,
            timings_s=timings,
        )  # fmt: skip
    except Exception as exc:  # one bad measurement never kills a run
        return PoseEstimate(m.id, method, Status.ERROR, reason=f"{type(exc).__name__}: {exc}",
                            error_trace=traceback.format_exc())  # fmt: skip


def estimate_dataset(
    dataset: Any,
    cfgs: dict[str, Prototype1Config] | None = None,
    *,
    ids: Any = None,
    progress: Any = None,
    keep_measurements: bool = False,
) -> Any:
    """Every measurement of a dataset through Prototype I: a
    :class:`pepperjax.evaluation.DatasetRun` (rows in the results schema; no platform frame, so
    the ``P``-frame columns are NaN and ``err3d_m_mm`` is the cutting point's error in M; the
    set angles are in the measurements' metadata). An unreadable file gets a row with status
    ``unreadable``."""
    from .evaluation import DatasetRun, estimate_rows
    from .pipeline import PoseEstimate

    ids = list(dataset.ids if ids is None else ids)
    estimates, infos = [], {}
    for mid in ids:
        try:
            m = dataset.get(mid)
        except Exception as exc:  # an unreadable file never stops the run
            estimates.append(PoseEstimate(mid, "prototype1", Status.UNREADABLE,
                                          reason=f"{type(exc).__name__}: {exc}"))  # fmt: skip
        else:
            estimates.append(estimate_measurement(m, cfgs))
            infos[m.id] = m if keep_measurements else _Light.of(m)
        if progress is not None:
            progress.update(1)
    rows = estimate_rows(estimates, infos, to_platform=None)
    return DatasetRun(rows, estimates, infos)


class _Light(NamedTuple):
    """What the rows and figures need of a measurement (no image)."""

    id: str
    metadata: dict
    truth: Any
    image_height_mm: float
    camera: Any
    camera_from_lidar: Any

    @classmethod
    def of(cls, m: Any) -> _Light:
        return cls(m.id, dict(m.metadata), m.truth, m.image_height_mm, m.camera,
                   m.camera_from_lidar)  # fmt: skip


def run_configured(cfg: Any, *, keep_measurements: bool = False) -> Any:
    """``pepperjax estimate pipeline=prototype1``: the configured dataset (a plain mapping of the
    composed config: ``dataset``, ``rig``, ``pipeline``, ``progress``) through
    :func:`estimate_dataset`; the dataset is normally one written by
    ``pepperjax simulate prototype1`` (``dataset.path``)."""
    import logging

    from .config import open_measurements

    cfgs = config_from_mapping(cfg.get("pipeline"))  # config errors before any measurement
    ds, ids = open_measurements(cfg["dataset"], log=logging.getLogger("pepperjax.estimate").info,
                                rig=cfg.get("rig"))  # fmt: skip
    bar = None
    if cfg.get("progress", True) and ids:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(ids), desc="prototype1", unit="meas")
    try:
        return estimate_dataset(ds, cfgs, ids=ids, progress=bar,
                                keep_measurements=keep_measurements)  # fmt: skip
    finally:
        if bar is not None:
            bar.close()
