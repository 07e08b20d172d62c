r"""LIDAR slices to the target's surface cloud (thesis §3.3.2, Appendix A).

Stages, each a pure function:

1. :func:`slices_to_points` — slices taken at slider heights ``h`` to points in frame M,
   ``(r cos theta, r sin theta, h)`` (JAX, fixed shapes with a ``valid`` mask).
2. :func:`crop` — the harvest area (JAX): ``100 <= x <= 500`` mm forward and ``|y| <= 200`` mm
   (Appendix A's ``d_min``, ``d_max``, ``side_lim``). §3.3.2's text calls the zone "400 mm wide and
   800 mm long"; the code's depth window is 400 mm (100-500 mm), which we follow.
3. :func:`project_to_image` / :func:`in_segment` — points projected into the registration image
   (eq. 3-16..3-21 through :func:`pepperjax.camera.project_points`) with
   ``P_C = R_cl (P_M - (0, 0, h)) + t_cl`` (``h`` = slider height of that image, see
   ``docs/architecture.md``); points falling inside the target's mask (or, as the thesis did, its
   bounding box) are kept (JAX).
4. :func:`dbscan` (scikit-learn) and :func:`largest_cluster` with a :class:`ClusterInfo`.
5. :func:`grid_surface` — the cluster re-sampled as a height field ``x(y, z)`` on an ``n x n``
   lattice over its ``(y, z)`` bounding box (SciPy; Appendix A used MATLAB's
   ``scatteredInterpolant(..., 'natural', 'none')`` over a 100 x 100 lattice).
6. :func:`equalize` — equal target and model point counts, by random deletion (the thesis) or by
   keeping both masks.

Gridding and equal counts (``docs/gridding.md``: a ``pepperjax sweep`` over
``cloud.interpolation`` and ``cloud.equalize`` on the twin's angle test): the defaults are
``method="linear"`` (natural neighbour, the thesis's choice, is no better: paired differences of
+0.05 mm for rigid CPD and +0.24 mm for affine, within one standard error, and ~40x slower) and
``mode="mask"`` (random deletion gives the same error within +0.04 mm, but is random and discards
measured points).

All lengths are mm, angles rad. Pixel coordinates are 0-based ``(column, row)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from ._errors import InputError
from .geometry import Transform

__all__ = [
    "ClusterInfo",
    "GridMethod",
    "crop",
    "dbscan",
    "equalize",
    "grid_surface",
    "in_segment",
    "largest_cluster",
    "project_to_image",
    "slices_to_points",
    "to_camera",
]

GridMethod = Literal["linear", "natural", "nearest", "rbf"]

#: URG-04LX: ranges below 20 mm are error codes (0-19), not distances.
MIN_RANGE_MM = 20.0


# --------------------------------------------------------------------------------------------
# checks


def _shape(x: Any) -> tuple[int, ...]:
    return tuple(np.shape(x))


def _check_points(points: Any, field: str = "points", *, allow_empty: bool = True) -> None:
    s = _shape(points)
    if len(s) != 2 or s[1] != 3:
        raise InputError(field, points, "must have shape (N, 3) (frame M, mm)")
    if not allow_empty and s[0] == 0:
        raise InputError(field, points, "is empty (no points)")


def _check_valid(valid: Any, n: int, field: str = "valid") -> None:
    if _shape(valid) != (n,):
        raise InputError(field, valid, f"must have shape ({n},), one flag per point")


def _check_range(field: str, value: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise InputError(field, value, "must be a (low, high) pair in mm") from exc
    if not lo <= hi:
        raise InputError(field, value, "low must not exceed high")
    return lo, hi


# --------------------------------------------------------------------------------------------
# 1-3: points, harvest area, projection (JAX)


def slices_to_points(
    ranges_mm: ArrayLike,
    angles_rad: ArrayLike,
    heights_mm: ArrayLike,
    *,
    min_range_mm: float | int = MIN_RANGE_MM,
) -> tuple[Float[Array, "N 3"], Bool[Array, " N"]]:
    """LIDAR slices to points in frame M: ``(r cos theta, r sin theta, h)`` (architecture.md).

    Parameters
    ----------
    ranges_mm : (S, B)
        Range of beam ``b`` in slice ``s`` (mm); NaN where there was no return; values below
        ``min_range_mm`` are the URG-04LX's error codes.
    angles_rad : (B,)
        Beam angles, counter-clockwise about ``z`` from ``x`` (rad).
    heights_mm : (S,)
        Slider height of each slice (mm).
    min_range_mm : float
        Ranges below this are invalid (default 20 mm).

    Returns
    -------
    points : (S*B, 3) float
        Row ``s * B + b``; invalid rows are zeros.
    valid : (S*B,) bool
        Finite range ``>= min_range_mm``.
    """
    rs, as_, hs = _shape(ranges_mm), _shape(angles_rad), _shape(heights_mm)
    if len(rs) != 2:
        raise InputError("ranges_mm", ranges_mm, "must have shape (S, B): slices x beams")
    if as_ != (rs[1],):
        raise InputError("angles_rad", angles_rad, f"must have shape (B,) = ({rs[1]},)")
    if hs != (rs[0],):
        raise InputError("heights_mm", heights_mm, f"must have shape (S,) = ({rs[0]},)")
    return _slices_to_points(ranges_mm, angles_rad, heights_mm, min_range_mm)


@jax.jit
def _slices_to_points(r, th, h, min_range):
    dtype = jnp.result_type(jnp.float32, jnp.asarray(r).dtype)
    r = jnp.asarray(r, dtype)
    th = jnp.asarray(th, dtype)
    h = jnp.asarray(h, dtype)
    valid = jnp.isfinite(r) & (r >= min_range)
    rr = jnp.where(valid, r, 0.0)
    x = rr * jnp.cos(th)[None, :]
    y = rr * jnp.sin(th)[None, :]
    z = jnp.where(valid, jnp.broadcast_to(h[:, None], r.shape), 0.0)
    pts = jnp.stack([x, y, z], axis=-1).reshape(-1, 3)
    return pts, valid.reshape(-1)


def crop(
    points: ArrayLike,
    valid: ArrayLike,
    *,
    depth_mm: Sequence[Any] = (100.0, 500.0),
    lateral_mm: Sequence[Any] = (-200.0, 200.0),
    height_mm: Sequence[Any] | None = None,
) -> Bool[Array, " N"]:
    """Harvest area in frame M (thesis §3.3.2, Appendix A ``d_min``/``d_max``/``side_lim``).

    Keeps ``depth_mm[0] <= x <= depth_mm[1]``, ``lateral_mm[0] <= y <= lateral_mm[1]`` and, if
    given, ``height_mm[0] <= z <= height_mm[1]`` (bounds inclusive, as the code's
    ``x < d_min | x > d_max`` rejection). Returns the new ``valid`` mask.
    """
    _check_points(points)
    n = _shape(points)[0]
    _check_valid(valid, n)
    d = _check_range("depth_mm", depth_mm)
    l = _check_range("lateral_mm", lateral_mm)
    z = (-np.inf, np.inf) if height_mm is None else _check_range("height_mm", height_mm)
    return _crop(points, valid, jnp.asarray([d, l, z], jnp.float32))


@jax.jit
def _crop(points, valid, bounds):
    p = jnp.asarray(points)
    inside = jnp.all((p >= bounds[:, 0]) & (p <= bounds[:, 1]), axis=-1)
    return jnp.asarray(valid, bool) & inside


def _extrinsics(camera_from_lidar: Transform | tuple) -> Transform:
    """The LIDAR -> camera map as a :class:`~pepperjax.geometry.Transform` (float32).

    A Transform is taken as it is; the ``(R, t)`` pair a :class:`pepperjax.io.Measurement`
    stores is turned into a rigid one here, once.
    """
    if isinstance(camera_from_lidar, Transform):
        return camera_from_lidar
    try:
        R, t = camera_from_lidar
    except (TypeError, ValueError) as exc:
        raise InputError(
            "camera_from_lidar", camera_from_lidar, "must be a Transform or a pair (R, t)"
        ) from exc
    if _shape(R) != (3, 3):
        raise InputError("camera_from_lidar", R, "rotation R_cl must have shape (3, 3)")
    if _shape(t) not in ((3,), (3, 1)):
        raise InputError("camera_from_lidar", t, "translation t_cl must have shape (3,)")
    t = jnp.asarray(t, jnp.float32).reshape(3)
    return Transform.similarity(jnp.asarray(R, jnp.float32), jnp.ones((), jnp.float32), t)


def to_camera(
    points: ArrayLike, camera_from_lidar: Transform | tuple, image_height_mm: float | ArrayLike
) -> Float[Array, "N 3"]:
    """Frame M to the camera frame C of an image taken at slider height ``h`` (mm).

    ``P_C = R_cl (P_M - (0, 0, h)) + t_cl`` (docs/architecture.md); ``camera_from_lidar`` is a
    :class:`~pepperjax.geometry.Transform` or the measurement's ``(R_cl, t_cl)`` pair.
    """
    _check_points(points)
    T = _extrinsics(camera_from_lidar)
    h = jnp.asarray(image_height_mm, jnp.float32)
    if h.shape != ():
        raise InputError("image_height_mm", image_height_mm, "must be a scalar (mm)")
    p = jnp.asarray(points, jnp.float32)
    return T.apply(p - jnp.stack([0.0 * h, 0.0 * h, h]))


def project_to_image(
    points: ArrayLike,
    camera: Any,
    camera_from_lidar: Any,
    image_height_mm: float | ArrayLike,
) -> Float[Array, "N 2"]:
    """Pixels of points of frame M in the image taken at slider height ``image_height_mm``.

    :func:`to_camera` then :func:`pepperjax.camera.project_points` (eq. 3-16..3-21). Points behind
    the camera (``z_C <= 0``) give NaN pixels.

    Returns
    -------
    (N, 2) float
        0-based ``(column, row)``.
    """
    from .camera import project_points

    return project_points(to_camera(points, camera_from_lidar, image_height_mm), camera)


def in_segment(
    points: ArrayLike,
    valid: ArrayLike,
    mask: ArrayLike,
    camera: Any,
    camera_from_lidar: Any,
    image_height_mm: float | ArrayLike,
    *,
    mode: str = "mask",
) -> Bool[Array, " N"]:
    """Points whose projection falls on the target's segment (thesis §3.3.2).

    Parameters
    ----------
    points, valid : (N, 3), (N,)
        Frame M, mm; the current mask.
    mask : (H, W) bool
        The target's pixels in the registration image (``Target.mask``).
    camera, camera_from_lidar, image_height_mm
        See :func:`project_to_image`.
    mode : {"mask", "bbox"}
        ``"mask"`` keeps points whose rounded pixel is in the mask; ``"bbox"`` those inside the
        mask's bounding box, as Appendix A did.

    Returns
    -------
    (N,) bool
        ``valid`` and in front of the camera and on the segment.
    """
    _check_points(points)
    n = _shape(points)[0]
    _check_valid(valid, n)
    if len(_shape(mask)) != 2:
        raise InputError("mask", mask, "must be an (H, W) boolean image mask")
    if mode not in ("mask", "bbox"):
        raise InputError("mode", mode, "must be 'mask' or 'bbox'")
    m = jnp.asarray(mask, bool)
    if mode == "bbox":
        rows = jnp.any(m, axis=1)
        cols = jnp.any(m, axis=0)
        H, W = m.shape
        r_idx = jnp.arange(H)
        c_idx = jnp.arange(W)
        r0, r1 = jnp.min(jnp.where(rows, r_idx, H)), jnp.max(jnp.where(rows, r_idx, -1))
        c0, c1 = jnp.min(jnp.where(cols, c_idx, W)), jnp.max(jnp.where(cols, c_idx, -1))
        m = (
            (r_idx[:, None] >= r0) & (r_idx[:, None] <= r1)
            & (c_idx[None, :] >= c0) & (c_idx[None, :] <= c1)
        )
    px = project_to_image(points, camera, camera_from_lidar, image_height_mm)
    return _on_mask(px, jnp.asarray(valid, bool), m)


@jax.jit
def _on_mask(px, valid, m):
    H, W = m.shape
    finite = jnp.all(jnp.isfinite(px), axis=-1)
    c = jnp.round(jnp.where(finite, px[:, 0], -1.0)).astype(jnp.int32)
    r = jnp.round(jnp.where(finite, px[:, 1], -1.0)).astype(jnp.int32)
    inside = finite & (c >= 0) & (c < W) & (r >= 0) & (r < H)
    hit = m[jnp.clip(r, 0, H - 1), jnp.clip(c, 0, W - 1)]
    return valid & inside & hit


# --------------------------------------------------------------------------------------------
# 4: clustering (scikit-learn)


class ClusterInfo(NamedTuple):
    """Summary of a DBSCAN labelling (:func:`largest_cluster`).

    Attributes
    ----------
    n_clusters : int
        Number of clusters (noise excluded).
    sizes : tuple of int
        Cluster sizes, largest first.
    n_noise : int
        Points labelled noise (-1).
    second_ratio : float
        Second-largest / largest size (0 with fewer than two clusters): near 1 means the fruit
        came out in pieces of comparable size (the pipeline's "dbscan_split").
    label : int
        Label of the largest cluster (-1 if there is none).
    extent_mm : (float, float, float)
        Bounding-box extent of the largest cluster along x, y, z (mm); a lateral (y) extent much
        wider than one fruit suggests several fruits merged (the pipeline's "merged").
    """

    n_clusters: int
    sizes: tuple[int, ...]
    n_noise: int
    second_ratio: float
    label: int
    extent_mm: tuple[float, float, float]


def dbscan(
    points: ArrayLike, *, eps: float | int = 10.0, min_pts: int | np.integer = 15
) -> Int[np.ndarray, " N"]:
    """DBSCAN labels of a cloud (scikit-learn), thesis ``eps = 10`` mm, ``minPts = 15``.

    Returns labels ``0, 1, ...`` per cluster and ``-1`` for noise. scikit-learn's
    ``min_samples`` counts the point itself, as does the thesis's MATLAB ``dbscan`` (its
    neighbourhood is a ``rangesearch`` that returns the query point), and both use ``<= eps``; so
    ``min_pts`` is passed through unchanged (``tests/test_cloud.py`` checks the boundary case).
    """
    from sklearn.cluster import DBSCAN

    _check_points(points, allow_empty=False)
    if not np.isfinite(eps) or eps <= 0:
        raise InputError("eps", eps, "must be a positive distance in mm")
    if isinstance(min_pts, bool) or int(min_pts) != min_pts or min_pts < 1:
        raise InputError("min_pts", min_pts, "must be an integer >= 1")
    p = np.asarray(points, np.float64)
    if not np.all(np.isfinite(p)):
        raise InputError("points", points, "must be finite (select the valid points first)")
    return DBSCAN(eps=float(eps), min_samples=int(min_pts)).fit_predict(p).astype(np.int64)


def largest_cluster(
    points: ArrayLike, labels: ArrayLike
) -> tuple[Float[np.ndarray, "K 3"], ClusterInfo]:
    """Points of the largest DBSCAN cluster (Appendix A; ties go to the lowest label).

    Returns ``(points (K, 3), ClusterInfo)``; ``K = 0`` when every point is noise.
    """
    _check_points(points, allow_empty=False)
    p = np.asarray(points)
    lab = np.asarray(labels)
    if lab.shape != (p.shape[0],):
        raise InputError("labels", labels, f"must have shape ({p.shape[0]},)")
    n_noise = int(np.sum(lab < 0))
    good = lab[lab >= 0]
    if good.size == 0:
        info = ClusterInfo(0, (), n_noise, 0.0, -1, (0.0, 0.0, 0.0))
        return p[:0], info
    counts = np.bincount(good)
    present = np.flatnonzero(counts)
    best = int(np.argmax(counts))
    sizes = tuple(int(v) for v in sorted(counts[present], reverse=True))
    ratio = sizes[1] / sizes[0] if len(sizes) > 1 else 0.0
    cluster = p[lab == best]
    extent = tuple(float(v) for v in np.ptp(cluster, axis=0))
    info = ClusterInfo(len(sizes), sizes, n_noise, float(ratio), best, extent)
    return cluster, info


# --------------------------------------------------------------------------------------------
# 5: gridding (SciPy; MetPy for natural neighbour)


def _natural(yz: np.ndarray, x: np.ndarray, gy: np.ndarray, gz: np.ndarray) -> np.ndarray:
    try:
        from metpy.interpolate import natural_neighbor_to_grid
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise InputError(
            "method", "natural", "needs MetPy (pip install 'metpy>=1.6,<2')"
        ) from exc
    # MetPy raises ZeroDivisionError when a node is exactly collinear with two data points, which
    # LIDAR slices (many points sharing one z) make common: query a copy of the lattice shrunk by
    # 1e-6 about its centre and offset by a tiny irrational fraction of a spacing (< 1e-4 mm).
    cy, cz = 0.5 * (gy.min() + gy.max()), 0.5 * (gz.min() + gz.max())
    eps_y = 1.2345e-6 * max(float(np.ptp(gy)), 1.0)
    eps_z = 1.4142e-6 * max(float(np.ptp(gz)), 1.0)
    qy = cy + (gy - cy) * (1.0 - 1e-6) + eps_y
    qz = cz + (gz - cz) * (1.0 - 1e-6) + eps_z
    try:
        return np.asarray(natural_neighbor_to_grid(yz[:, 0], yz[:, 1], x, qy, qz), np.float64)
    except ZeroDivisionError as exc:  # pragma: no cover - needs an exactly degenerate node
        raise InputError("points", yz, "natural-neighbour gridding hit a degenerate node") from exc


def grid_surface(
    points: ArrayLike,
    n: int,
    *,
    method: str = "linear",
) -> tuple[Float[np.ndarray, "M 3"], Bool[np.ndarray, " M"]]:
    """Re-sample a surface cloud as a height field ``x(y, z)`` on an ``n x n`` lattice.

    The lattice spans the cloud's ``(y, z)`` bounding box (Appendix A: ``linspace(min, max)``
    over both, 100 x 100, ``scatteredInterpolant(..., 'natural', 'none')``).

    Parameters
    ----------
    points : (N, 3)
        Surface points (frame M, mm), ``N >= 3`` not all on one line in ``(y, z)``.
    n : int
        Lattice size per side (static), ``>= 2``.
    method : {"linear", "natural", "nearest", "rbf"}
        ``"linear"``: SciPy ``LinearNDInterpolator`` (Delaunay, barycentric); ``"natural"``:
        Sibson natural-neighbour interpolation, the thesis's method, through MetPy's
        ``natural_neighbor_to_grid`` (optional dependency, ~30x slower than linear);
        ``"nearest"``: ``NearestNDInterpolator``; ``"rbf"``: ``RBFInterpolator``
        (thin-plate spline, 32 neighbours). All are masked outside the convex hull.

    Returns
    -------
    grid : (n*n, 3) float32
        Row ``i * n + j`` is the node ``(z_i, y_j)`` (height major, as
        :meth:`pepperjax.models.TruncatedCone.grid`). Masked rows hold ``x`` = the cloud's median
        depth (finite, safe to pass to CPD with the mask).
    mask : (n*n,) bool
        True inside the convex hull of the cloud's ``(y, z)``.

    Notes
    -----
    The natural-neighbour candidates on PyPI: ``naturalneighbor`` (0.2.1, 2018, unmaintained, a
    3-D discrete approximation), ``natinterp3d`` (3-D), MetPy (1.7, maintained; a 2-D Sibson
    implementation, pure Python per lattice node). MetPy is the one that matches the thesis's
    2-D ``scatteredInterpolant``; it is optional and not the default (``docs/gridding.md``: no
    gain in cutting-point error over ``"linear"``, about 40x slower per 50 x 50 grid).
    """
    from scipy.interpolate import (
        LinearNDInterpolator,
        NearestNDInterpolator,
        RBFInterpolator,
    )
    from scipy.spatial import Delaunay, QhullError
    from threadpoolctl import threadpool_limits

    _check_points(points, allow_empty=False)
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 2:
        raise InputError("n", n, "must be an int >= 2 (lattice nodes per side)")
    if method not in ("linear", "natural", "nearest", "rbf"):
        raise InputError("method", method, "must be 'linear', 'natural', 'nearest' or 'rbf'")
    p = np.asarray(points, np.float64)
    if not np.all(np.isfinite(p)):
        raise InputError("points", points, "must be finite")
    if p.shape[0] < 3:
        raise InputError("points", points, "needs at least 3 points to grid a surface")
    yz, x = p[:, 1:3], p[:, 0]
    try:
        tri = Delaunay(yz)
    except QhullError as exc:
        raise InputError("points", points, "(y, z) are degenerate (collinear)") from exc
    # SciPy computes the barycentric transforms with one tiny LAPACK call per triangle; a threaded
    # BLAS makes that 10-100x slower on a loaded machine (0.1-2 s instead of 10 ms): use one thread.
    with threadpool_limits(limits=1, user_api="blas"):
        tri.transform  # noqa: B018 - computed and cached here
    ys = np.linspace(yz[:, 0].min(), yz[:, 0].max(), int(n))
    zs = np.linspace(yz[:, 1].min(), yz[:, 1].max(), int(n))
    gz, gy = np.meshgrid(zs, ys, indexing="ij")
    q = np.stack([gy.ravel(), gz.ravel()], axis=-1)
    inside = tri.find_simplex(q, tol=1e-9) >= 0
    if method == "linear":
        v = LinearNDInterpolator(tri, x)(q)
    elif method == "nearest":
        v = NearestNDInterpolator(yz, x)(q)
    elif method == "rbf":
        v = RBFInterpolator(yz, x, neighbors=min(32, len(x)), kernel="thin_plate_spline")(q)
    else:
        v = _natural(yz, x, gy, gz).ravel()
    mask = inside & np.isfinite(v)
    v = np.where(mask, v, np.median(x))
    grid = np.stack([v, q[:, 0], q[:, 1]], axis=-1).astype(np.float32)
    return grid, mask


# --------------------------------------------------------------------------------------------
# 6: equal point counts


def equalize(
    target: ArrayLike,
    t_mask: ArrayLike,
    model: ArrayLike,
    m_mask: ArrayLike,
    *,
    key: Any = None,
    rng: np.random.Generator | None = None,
    mode: str = "mask",
) -> tuple[Any, Any, Any, Any]:
    """Equal numbers of target and model points for CPD (Appendix A).

    Parameters
    ----------
    target, t_mask : (N, 3), (N,)
        Gridded target surface and its mask.
    model, m_mask : (M, 3), (M,)
        Model surface and its mask.
    key : jax PRNG key, optional
        Randomness for ``"delete"`` (keyword-only); or
    rng : numpy Generator, optional
        the same from NumPy. One of the two is needed for ``"delete"``.
    mode : {"delete", "mask"}
        ``"delete"``: the thesis's random deletion: valid points of the larger set are dropped at
        random until both have ``min(sum(t_mask), sum(m_mask))``; the arrays keep their shapes
        and the dropped points are masked out (so the result is jit/vmap-friendly and identical
        to deleting them for a masked CPD). ``"mask"``: the inputs unchanged (CPD uses the masks;
        the default, see ``docs/gridding.md``).

    Returns
    -------
    target, t_mask, model, m_mask
        Same shapes as given.

    Notes
    -----
    Appendix A draws the indices to delete from the *other* set's size (``randperm(size(mdlX, 1),
    del_nr)`` used on the target), so only the first ``M`` target points could be deleted; here
    every valid point is equally likely.
    """
    _check_points(target, "target")
    _check_points(model, "model")
    n, m = _shape(target)[0], _shape(model)[0]
    _check_valid(t_mask, n, "t_mask")
    _check_valid(m_mask, m, "m_mask")
    if mode not in ("delete", "mask"):
        raise InputError("mode", mode, "must be 'delete' or 'mask'")
    if mode == "mask":
        return target, t_mask, model, m_mask
    if key is None and rng is None:
        raise InputError("key", key, "mode='delete' needs key= (JAX) or rng= (NumPy)")
    if key is not None:
        k_t, k_m = jax.random.split(key)
        u_t = jax.random.uniform(k_t, (n,))
        u_m = jax.random.uniform(k_m, (m,))
        tm, mm = _keep_random(jnp.asarray(t_mask, bool), jnp.asarray(m_mask, bool), u_t, u_m)
        return target, tm, model, mm
    tm, mm = np.asarray(t_mask, bool), np.asarray(m_mask, bool)
    k = min(int(tm.sum()), int(mm.sum()))

    def keep(mask: np.ndarray, u: np.ndarray) -> np.ndarray:
        rank = np.argsort(np.argsort(np.where(mask, u, np.inf), kind="stable"), kind="stable")
        return mask & (rank < k)

    return target, keep(tm, rng.random(n)), model, keep(mm, rng.random(m))


@jax.jit
def _keep_random(t_mask, m_mask, u_t, u_m):
    k = jnp.minimum(jnp.sum(t_mask), jnp.sum(m_mask))

    def keep(mask, u):
        score = jnp.where(mask, u, jnp.inf)
        rank = jnp.argsort(jnp.argsort(score))
        return mask & (rank < k)

    return keep(t_mask, u_t), keep(m_mask, u_m)
