"""The Prototype II pose-estimation pipeline: one measurement in, a pose and a cutting point out.

Stages (thesis §3.3.2, Fig. 3-9), each a function of another module:

1. :func:`pepperjax.vision.select_target` — the fruit segment nearest the camera's centre row in the
   registration frame (HSV-S detection, §2.2.3);
2. :func:`pepperjax.cloud.slices_to_points` + :func:`~pepperjax.cloud.crop` — LIDAR slices to
   points in frame M, cropped to the harvest area;
3. :func:`pepperjax.cloud.in_segment` — points projected into the image (eq. 3-16..3-21) and kept
   inside the target's segment;
4. :func:`pepperjax.cloud.dbscan` + :func:`~pepperjax.cloud.largest_cluster` — noise and other
   fruits removed;
5. :func:`pepperjax.cloud.grid_surface` — the cluster as an ``n x n`` height field, the model as the
   same kind of grid (:meth:`pepperjax.models.TruncatedCone.grid`);
6. :func:`pepperjax.cpd.register` — rigid (with scale) or affine CPD, ``X ~ s R Y + t``;
7. :func:`pepperjax.stem.estimate_stem` — cutting point, axis, roll/pitch/yaw (eq. 3-22..3-24).

:func:`estimate` never raises on a bad measurement: it returns a :class:`PoseEstimate` whose
``status`` (a :class:`pepperjax.Status`) says what happened and ``reason`` why. Statuses that carry
a cutting point (:data:`pepperjax.FITTED`): ``ok``, ``dbscan_split`` (the fruit's points fell into
several clusters of comparable size; the largest was fitted, as the thesis did) and
``dbscan_merged`` (the cluster is wider than one fruit). Statuses without one: ``no_target``,
``no_points``, ``fit_failed``, ``error``.
:func:`estimate_batch` runs stages 1-5 per measurement and the registrations of many measurements
as one vmapped CPD call over the fixed-size (padded, masked) grids.
"""

from __future__ import annotations

import time
import traceback
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from scipy import ndimage

from . import cloud, cpd, stem, vision
from ._errors import InputError
from ._status import FITTED, Status
from .cpd._multires import check_schedule
from .models import TruncatedCone

__all__ = [
    "FITTED",  # re-exported from pepperjax._status
    "CPDParams",
    "CloudParams",
    "PipelineConfig",
    "PoseEstimate",
    "Status",  # re-exported from pepperjax._status
    "estimate",
    "estimate_batch",
    "prepare",
    "registered_centroid",
    "scene_checks",
]


@dataclass(frozen=True)
class CloudParams:
    """Point-cloud stage settings (thesis Appendix A defaults).

    Attributes
    ----------
    depth_mm, lateral_mm : (lo, hi)
        Harvest area in frame M: ``x`` (forward) and ``y`` (lateral) limits, mm.
    segment_mode : {"mask", "bbox"}
        Keep points projecting inside the target's mask (default) or its bounding box (thesis).
    eps_mm, min_pts : DBSCAN radius (mm) and minimum neighbourhood size (thesis: 10, 15).
    min_points : int
        Fewer points than this after any stage gives status ``no_points``.
    split_ratio : float
        Second-largest / largest cluster size above which the result is flagged ``dbscan_split``.
    merged_width_mm : float
        A cluster wider than this across its main axis (in the y-z plane) is flagged
        ``dbscan_merged``.
    interpolation : str
        Gridding method of :func:`pepperjax.cloud.grid_surface`.
    equalize : {"mask", "delete"}
        Equal point counts by masks (default) or by random deletion as the thesis did.
    """

    depth_mm: tuple[float, float] = (100.0, 500.0)
    lateral_mm: tuple[float, float] = (-200.0, 200.0)
    segment_mode: str = "mask"
    eps_mm: float = 10.0
    min_pts: int = 15
    min_points: int = 30
    split_ratio: float = 0.3
    merged_width_mm: float = 65.0
    interpolation: str = "linear"
    equalize: str = "mask"


def _default_strategies() -> tuple[cpd.MStep, ...]:
    return (cpd.Affine(), cpd.Rigid())


@dataclass(frozen=True)
class CPDParams:
    """Registration settings: ``method`` (a name), outlier weight ``w``, stopping.

    ``strategies`` are the M-steps (:class:`pepperjax.cpd.MStep`) the method names refer to, each
    by its ``name``: by default affine and rigid with scale (eq. 3-3), as the thesis compared;
    add an ``MStep`` subclass here to run another registration through the pipeline.

    ``coarse_iter > 0`` with ``coarse_stride > 1`` runs the first ``coarse_iter`` of the
    ``max_iter`` EM iterations on every ``coarse_stride``-th point of both sets
    (:func:`pepperjax.cpd.register_coarse_to_fine`, an approximation of exact EM; at grid 100,
    stride 4 is about grid-50 density). The defaults (1, 0) are exact EM.
    """

    method: str = "affine"
    w: float = 0.1
    max_iter: int = 30
    tol: float = 1e-5
    strategies: tuple[cpd.MStep, ...] = field(default_factory=_default_strategies)
    coarse_stride: int = 1
    coarse_iter: int = 0

    def __post_init__(self):
        check_schedule(self.coarse_stride, self.coarse_iter, ("coarse_stride", "coarse_iter"))

    @property
    def coarse_to_fine(self) -> bool:
        """Whether registrations start with a strided coarse stage."""
        return self.coarse_iter > 0 and self.coarse_stride > 1

    @property
    def names(self) -> tuple[str, ...]:
        """The method names ``strategies`` provide."""
        return tuple(s.name for s in self.strategies)

    def strategy(self, name: str | None = None) -> cpd.MStep:
        """The M-step of method ``name`` (default: ``method``)."""
        name = self.method if name is None else name
        for s in self.strategies:
            if s.name == name:
                return s
        raise InputError("cpd.method", name, f"expected one of {list(self.names)}")


@dataclass(frozen=True)
class PipelineConfig:
    """Everything :func:`estimate` needs (the apps build it from their configs).

    ``grid`` is the lattice size n of both the target and the model surfaces (thesis: 100;
    50 is four times cheaper); ``delta_mm`` the cutting-point distance above the fruit top.
    ``scene_checks`` computes :func:`scene_checks` on every fitted estimate (the posterior's
    evidence; about a tenth of a grid-50 measurement's time): runs that read no posterior may
    turn it off, which leaves ``free_top`` and ``seg_cover`` NaN and changes nothing else.
    """

    vision: Any = None  # pepperjax.vision.VisionParams; None -> its defaults
    cloud: CloudParams = field(default_factory=CloudParams)
    cpd: CPDParams = field(default_factory=CPDParams)
    model: Any = field(default_factory=TruncatedCone)
    grid: int = 50
    delta_mm: float = 10.0
    seed: int = 0
    scene_checks: bool = True

    def __post_init__(self):
        if int(self.grid) < 4:
            raise InputError("grid", self.grid, "the surface lattice needs n >= 4")
        if self.cpd.method not in self.cpd.names:
            names = list(self.cpd.names)
            raise InputError("cpd.method", self.cpd.method, f"expected one of {names}")
        if self.cloud.eps_mm <= 0:
            raise InputError("cloud.dbscan.eps", self.cloud.eps_mm, "must be > 0 mm")
        if self.cloud.min_pts < 1:
            raise InputError("cloud.dbscan.min_pts", self.cloud.min_pts, "must be >= 1")


@dataclass
class PoseEstimate:
    """The result of one measurement through the pipeline (frame M, mm, rad).

    ``cutting_point``, ``top_centre``, ``axis`` and the angles are None unless ``status`` is in
    :data:`FITTED`. ``points`` holds the cluster points that were gridded (the posterior uses them),
    ``target`` the gridded target surface and its mask. ``free_top`` and ``seg_cover`` check the
    fitted model against the rest of the scene (:func:`scene_checks`; NaN when not fitted).
    ``timings_s`` has one entry per stage (run time, JAX compilation excluded; the scene checks
    count to ``stem``) and ``compile`` (the tracing and compilation this measurement triggered:
    first shapes of a process only).
    """

    measurement_id: str
    method: str
    status: Status
    reason: str = ""
    result: Any = None
    cutting_point: np.ndarray | None = None
    top_centre: np.ndarray | None = None
    axis: np.ndarray | None = None
    roll: float | None = None
    pitch: float | None = None
    yaw: float | None = None
    n_points: int = 0
    n_cropped: int = 0
    n_segment: int = 0
    n_clusters: int = 0
    n_cluster: int = 0
    points: np.ndarray | None = None
    target: tuple[np.ndarray, np.ndarray] | None = None
    bbox: tuple[int, int, int, int] | None = None
    free_top: float = float("nan")
    seg_cover: float = float("nan")
    timings_s: dict[str, float] = field(default_factory=dict)
    error_trace: str = ""  # for status "error": the traceback of the exception

    @property
    def fitted(self) -> bool:
        """True when a cutting point was computed."""
        return self.status in FITTED


@dataclass
class _Prepared:
    """Stages 1-5 of one measurement: a gridded target ready for CPD, or a final status."""

    estimate: PoseEstimate
    X: np.ndarray | None = None
    x_mask: np.ndarray | None = None
    scene: tuple[Any, np.ndarray] | None = None  # (measurement, target mask): scene_checks


_COMPILE_S = [0.0]  # seconds JAX has spent tracing and compiling in this process


def _on_jax_event(event: str, duration: float, **_: Any) -> None:
    if event.startswith(("/jax/core/compile/", "/jax/compilation_cache/")):
        _COMPILE_S[0] += float(duration)


jax.monitoring.register_event_duration_secs_listener(_on_jax_event)


class _Clock:
    """Stage timings with JAX's tracing/compilation taken out into their own ``compile`` entry,
    so that ``timings_s[stage]`` is the run time a warm process would see."""

    def __init__(self, timings: dict[str, float]):
        self.timings = timings
        self.t = time.perf_counter()
        self.c = _COMPILE_S[0]

    def lap(self, name: str) -> None:
        now, c = time.perf_counter(), _COMPILE_S[0]
        compiled = min(c - self.c, now - self.t)
        self.timings[name] = self.timings.get(name, 0.0) + now - self.t - compiled
        self.timings["compile"] = self.timings.get("compile", 0.0) + compiled
        self.t, self.c = now, c


def registered_centroid(measurement: Any) -> np.ndarray | None:
    """The registered target's centroid (x, y; px of the measurement's image) as the target
    search logged it: ``metadata["target_centroid_px"]`` (``pepperjax acquire``) or
    ``metadata["centroid_px"]`` (the simulator); None if neither is there. An acquisition
    record, not ground truth."""
    md = getattr(measurement, "metadata", None) or {}
    for key in ("target_centroid_px", "centroid_px"):
        v = md.get(key)
        if v is not None and np.shape(v) == (2,):
            return np.asarray(v, float)
    return None


def prepare(measurement: Any, cfg: PipelineConfig, method: str | None = None) -> _Prepared:
    """Run stages 1-5 (vision, cloud, clustering, gridding) of one measurement."""
    method = method or cfg.cpd.method
    est = PoseEstimate(measurement_id=str(measurement.id), method=method, status=Status.OK)
    clock = _Clock(est.timings_s)
    m = measurement
    try:
        params = cfg.vision if cfg.vision is not None else vision.VisionParams()
        target = vision.select_target(
            m.image, m.camera, params, registered_px=registered_centroid(m)
        )
        clock.lap("vision")
        if target is None:
            est.status, est.reason = Status.NO_TARGET, "no fruit segment near the centre row"
            return _Prepared(est)
        est.bbox = tuple(int(v) for v in target.bbox)

        pts, valid = cloud.slices_to_points(m.ranges_mm, m.angles_rad, m.heights_mm)
        pts = np.asarray(pts)
        valid = np.asarray(valid)
        est.n_points = int(valid.sum())
        c = cfg.cloud
        valid = np.asarray(cloud.crop(pts, valid, depth_mm=c.depth_mm, lateral_mm=c.lateral_mm))
        est.n_cropped = int(valid.sum())
        valid = np.asarray(
            cloud.in_segment(
                pts,
                valid,
                target.mask,
                m.camera,
                m.camera_from_lidar,
                m.image_height_mm,
                mode=c.segment_mode,
            )
        )
        est.n_segment = int(valid.sum())
        clock.lap("cloud")
        if est.n_segment < c.min_points:
            est.status = Status.NO_POINTS
            est.reason = f"{est.n_segment} LIDAR points in the target segment (< {c.min_points})"
            return _Prepared(est)

        seg = pts[valid]
        labels = cloud.dbscan(seg, eps=c.eps_mm, min_pts=c.min_pts)
        cluster, info = cloud.largest_cluster(seg, labels)
        clock.lap("dbscan")
        est.n_clusters = int(info.n_clusters)
        est.n_cluster = len(cluster)
        if est.n_cluster < c.min_points:
            est.status = Status.NO_POINTS
            est.reason = f"largest DBSCAN cluster has {est.n_cluster} points (< {c.min_points})"
            return _Prepared(est)
        if info.n_clusters > 1 and info.second_ratio > c.split_ratio:
            est.status = Status.DBSCAN_SPLIT
            est.reason = (
                f"{info.n_clusters} clusters, second/largest = {info.second_ratio:.2f}; "
                "fitting the largest"
            )
        pick = getattr(cfg.model, "pick_cluster", None)
        if pick is not None and info.n_clusters > 1:  # a model that picks the cluster it fits best
            k = int(pick(seg, labels))
            if k >= 0 and k != info.label:
                cluster = seg[labels == k]
                est.n_cluster = len(cluster)
                note = f"cluster {k} ({len(cluster)} points) fits the model best, not the largest"
                est.reason = est.reason.replace("fitting the largest", note) or note
        width = _cross_width(cluster)
        if width > c.merged_width_mm:
            est.status = Status.DBSCAN_MERGED
            est.reason = f"cluster {width:.0f} mm wide across its axis (> {c.merged_width_mm:.0f})"
        est.points = cluster

        X, x_mask = cloud.grid_surface(cluster, cfg.grid, method=c.interpolation)
        X, x_mask = np.asarray(X, np.float32), np.asarray(x_mask, bool)
        clock.lap("grid")
        if int(x_mask.sum()) < c.min_points:
            est.status, est.reason = Status.NO_POINTS, "gridded surface is (nearly) empty"
            return _Prepared(est)
        est.target = (X, x_mask)
        return _Prepared(est, X, x_mask, (m, np.asarray(target.mask, bool)))
    except Exception as exc:  # one bad measurement never stops a run
        est.status = Status.ERROR
        est.reason = f"{type(exc).__name__}: {exc}"
        est.error_trace = traceback.format_exc()
        return _Prepared(est)


def _cross_width(points: np.ndarray) -> float:
    """Extent (mm) of a cluster across its main axis, seen from the sensor (the y-z plane).

    One fruit is ~40-50 mm wide across its axis at any inclination; two fruits merged side by
    side are about twice that.
    """
    yz = points[:, 1:] - points[:, 1:].mean(axis=0)
    _, _, vt = np.linalg.svd(yz, full_matrices=False)
    return float(np.ptp(yz @ vt[-1]))


def _model_grid(cfg: PipelineConfig) -> tuple[jax.Array, jax.Array]:
    Y, y_mask = cfg.model.grid(int(cfg.grid))
    return jnp.asarray(Y, jnp.float32), jnp.asarray(y_mask, bool)


def _equalize(X, x_mask, Y, y_mask, cfg: PipelineConfig, key_id: str):
    if cfg.cloud.equalize == "mask":
        return X, x_mask, Y, y_mask
    # a stable seed per (run seed, measurement): Python's str hash changes between processes
    rng = np.random.default_rng([int(cfg.seed), zlib.crc32(key_id.encode())])
    return cloud.equalize(X, x_mask, np.asarray(Y), np.asarray(y_mask), rng=rng, mode="delete")


_TOP_SHARE = 0.3  # the model's top (stem end) share of its length that free_top looks at
_FREE_MM = 10.0  # a beam returning this far beyond the model's surface saw through it
_CHECK_GRID = 24


def scene_checks(fit: Any, model: Any, measurement: Any, mask: np.ndarray) -> tuple[float, float]:
    """Two checks of a fitted model against what the measurement saw besides the cluster.

    The model's visible-half lattice (``model.grid(24)``, the model frame's ``z`` along the axis,
    the stem end at its top) is carried into frame M by ``fit`` (a
    :class:`~pepperjax.geometry.Transform`, model -> M).

    Returns
    -------
    free_top : float
        Share of the lattice's top 30 % (of the axis span) that the LIDAR saw through: the beam of
        the nearest slice (within one slice spacing in height) and the nearest beam angle returned
        more than 10 mm beyond the point's range, or nothing. A fit to an occluding leaf or to a
        part of the fruit places the top where the scene is empty. NaN if no point was scanned.
    seg_cover : float
        Share of the target segment's pixels (``mask``, the registration image) covered by the
        lattice's image footprint (its projected nodes dilated by their median spacing): a fit
        that explains only a part of the segment (another object in it) covers little.
    """
    Y, ym = model.grid(_CHECK_GRID)
    Y = np.asarray(Y, float)[np.asarray(ym, bool)]
    P = np.asarray(fit.apply(Y), float)
    m = measurement
    # free space along the LIDAR's beams (frame M: r cos theta, r sin theta, slider height)
    ranges = np.asarray(m.ranges_mm, float)
    angles = np.asarray(m.angles_rad, float)
    heights = np.asarray(m.heights_mm, float)
    top = Y[:, 2] >= Y[:, 2].min() + (1.0 - _TOP_SHARE) * np.ptp(Y[:, 2])
    s = np.abs(P[:, 2, None] - heights[None]).argmin(axis=1)
    spacing = float(np.median(np.diff(np.sort(heights)))) if len(heights) > 1 else np.inf
    b = np.abs(np.arctan2(P[:, 1], P[:, 0])[:, None] - angles[None]).argmin(axis=1)
    r_model = np.hypot(P[:, 0], P[:, 1])
    r_seen = ranges[s, b]
    scanned = top & (np.abs(P[:, 2] - heights[s]) <= spacing)
    seen_through = ~np.isfinite(r_seen) | (r_seen > r_model + _FREE_MM)
    free_top = float(seen_through[scanned].mean()) if scanned.any() else float("nan")
    # the model's footprint in the registration image against the segment
    H, W = mask.shape
    uv = np.asarray(cloud.project_to_image(P, m.camera, m.camera_from_lidar, m.image_height_mm))
    inside = np.all(np.isfinite(uv), axis=1)
    col, row = np.round(uv[inside]).astype(int).T
    ok = (col >= 0) & (col < W) & (row >= 0) & (row < H)
    if not mask.any() or ok.sum() < 3:
        return free_top, 0.0 if mask.any() else float("nan")
    step = float(np.median(np.linalg.norm(np.diff(uv[inside][ok], axis=0), axis=1)))
    foot = np.zeros((H, W), bool)
    foot[row[ok], col[ok]] = True
    foot = ndimage.binary_dilation(foot, iterations=int(np.clip(np.ceil(step), 1, 8)))
    return free_top, float((foot & mask).sum() / mask.sum())


def _finish(
    est: PoseEstimate,
    result: Any,
    cfg: PipelineConfig,
    clock: _Clock,
    scene: tuple[Any, np.ndarray] | None = None,
) -> PoseEstimate:
    est.result = result
    code = int(np.asarray(result.status))
    if Status.from_solver(code) is Status.FIT_FAILED:
        est.status = Status.FIT_FAILED
        est.reason = f"CPD: {cpd.SolverCode.name(code)}"
        return est
    model, fit = cfg.model, result.transform
    if hasattr(model, "refine"):  # a model fitted with the pose from CPD's start (shapes)
        model, fit = model.refine(fit, est.points)
        clock.lap("shape")
    s = stem.estimate_stem(fit, model, cfg.delta_mm)
    est.cutting_point = np.asarray(s.cutting_point, float)
    est.top_centre = np.asarray(s.top_centre, float)
    est.axis = np.asarray(s.axis, float)
    est.roll, est.pitch, est.yaw = (float(s.roll), float(s.pitch), float(s.yaw))
    if not np.all(np.isfinite(est.cutting_point)):
        est.status, est.reason = Status.FIT_FAILED, "non-finite cutting point"
        est.cutting_point = None
    elif scene is not None and cfg.scene_checks:
        try:
            est.free_top, est.seg_cover = scene_checks(fit, model, *scene)
        except Exception:  # evidence only: a failed check leaves NaN (features: the mean fit)
            est.free_top = est.seg_cover = float("nan")
    clock.lap("stem")
    return est


def estimate(measurement: Any, cfg: PipelineConfig, method: str | None = None) -> PoseEstimate:
    """Estimate the pose and stem cutting point of one measurement.

    Parameters
    ----------
    measurement : pepperjax.io.Measurement
        LIDAR slices, registration image, camera, extrinsics.
    cfg : PipelineConfig
    method : str, optional
        A name of ``cfg.cpd.strategies`` ("rigid", "affine"); overrides ``cfg.cpd.method``.

    Returns
    -------
    PoseEstimate
        Never raises for a bad measurement: see ``status`` and ``reason``.
    """
    return _register_one(prepare(measurement, cfg, method), cfg)


def _register_one(prep: _Prepared, cfg: PipelineConfig) -> PoseEstimate:
    """Stages 6-7 for one prepared measurement (the method is ``prep.estimate.method``)."""
    est = prep.estimate
    if prep.X is None:
        return est
    clock = _Clock(est.timings_s)
    try:
        Y, y_mask = _model_grid(cfg)
        X, x_mask, Y, y_mask = _equalize(prep.X, prep.x_mask, Y, y_mask, cfg, est.measurement_id)
        kw: dict[str, Any] = dict(
            method=cfg.cpd.strategy(est.method),
            w=cfg.cpd.w,
            max_iter=cfg.cpd.max_iter,
            tol=cfg.cpd.tol,
            x_mask=jnp.asarray(x_mask),
            y_mask=jnp.asarray(y_mask),
        )
        if cfg.cpd.coarse_to_fine:
            kw.update(stride=cfg.cpd.coarse_stride, coarse_iter=cfg.cpd.coarse_iter)
            result = cpd.register_coarse_to_fine(jnp.asarray(X), jnp.asarray(Y), **kw)
        else:
            result = cpd.register(jnp.asarray(X), jnp.asarray(Y), **kw)
        jax.block_until_ready(result)
        clock.lap("cpd")
        return _finish(est, result, cfg, clock, prep.scene)
    except Exception as exc:
        est.status, est.reason = Status.ERROR, f"{type(exc).__name__}: {exc}"
        est.error_trace = traceback.format_exc()
        return est


def estimate_batch(
    measurements: Iterable[Any],
    cfg: PipelineConfig,
    methods: Sequence[str] | None = None,
    *,
    batch_size: int = 1,
    progress: Any = None,
) -> list[PoseEstimate]:
    """Estimate many measurements: stages 1-5 once per measurement, then CPD per method.

    With ``batch_size > 1`` the grids (all ``grid x grid``, padded and masked) of that many
    measurements are registered by one vmapped :func:`pepperjax.cpd.register_batch` call: the
    way to fill a GPU. On a CPU, ``batch_size=1`` (the default) is faster: each registration
    drops its masked points first and stops at its own convergence (``benchmark_pipeline.py``).
    With ``cloud.equalize == "delete"`` registrations always run one at a time.

    Returns estimates in the order (measurement, method) with ``methods`` innermost.
    """
    methods = list(methods or [cfg.cpd.method])
    if int(batch_size) < 1:
        raise InputError("batch_size", batch_size, "must be >= 1")
    if int(batch_size) > 1 and cfg.cpd.coarse_to_fine:
        raise InputError(
            "batch_size", batch_size, "coarse-to-fine CPD registers one measurement at a time (1)"
        )
    for mth in methods:
        if mth not in cfg.cpd.names:
            raise InputError("methods", mth, f"expected one of {list(cfg.cpd.names)}")
    out: list[PoseEstimate] = []
    pending: dict[str, list[tuple[int, _Prepared]]] = {m: [] for m in methods}
    Y, y_mask = _model_grid(cfg)

    def flush(mth: str) -> None:
        items = pending[mth]
        if not items:
            return
        t0, c0 = time.perf_counter(), _COMPILE_S[0]
        # pad a short last batch with copies so every call has the same shape (one compile)
        padded = items + [items[-1]] * (batch_size - len(items))
        Xs = jnp.asarray(np.stack([p.X for _, p in padded]))
        xm = jnp.asarray(np.stack([p.x_mask for _, p in padded]))
        res = cpd.register_batch(
            Xs,
            jnp.broadcast_to(Y, (len(padded), *Y.shape)),
            xm,
            jnp.broadcast_to(y_mask, (len(padded), *y_mask.shape)),
            method=cfg.cpd.strategy(mth),
            w=cfg.cpd.w,
            max_iter=cfg.cpd.max_iter,
            tol=cfg.cpd.tol,
        )
        jax.block_until_ready(res)
        compiled = _COMPILE_S[0] - c0
        dt = (time.perf_counter() - t0 - compiled) / len(items)
        for b, (slot, p) in enumerate(items):
            r = jax.tree_util.tree_map(
                lambda a, b=b: a[b] if hasattr(a, "ndim") and a.ndim else a, res
            )
            est = p.estimate
            est.timings_s["cpd"] = dt
            est.timings_s["compile"] = est.timings_s.get("compile", 0.0) + compiled / len(items)
            clock = _Clock(est.timings_s)
            try:
                out[slot] = _finish(est, r, cfg, clock, p.scene)
            except Exception as exc:
                est.status, est.reason = Status.ERROR, f"{type(exc).__name__}: {exc}"
                out[slot] = est
        items.clear()

    for m in measurements:
        base = None
        for mth in methods:
            if base is None:
                base = prepare(m, cfg, mth)
                prep = base
                # the other methods start from the prepared state (not from this one's fit)
                start = replace(base.estimate, timings_s=dict(base.estimate.timings_s))
            else:
                est = replace(start, method=mth, timings_s=dict(start.timings_s))
                prep = _Prepared(est, base.X, base.x_mask, base.scene)
            out.append(prep.estimate)
            if prep.X is None:
                continue
            if batch_size == 1 or cfg.cloud.equalize != "mask":
                out[-1] = _register_one(prep, cfg)
                continue
            pending[mth].append((len(out) - 1, prep))
            if len(pending[mth]) >= batch_size:
                flush(mth)
        if progress is not None:
            progress.update(1)
    for mth in methods:
        flush(mth)
    return out
