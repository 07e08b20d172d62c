r"""What the thesis's rig most likely was: rigid-motion error sources fitted to Table 3-2.

Many error sources of the angle test move the fruit rigidly with respect to the sensor: the
platform's mounting (rotation and offset), the servos' offsets, the fruit's mounting on the link
and a range bias (all ranges longer by ``b``: the cloud moves ``b`` along the beam to the fruit).
The estimate follows such a motion, so their effect can be applied *after* the estimate to the
signed errors of a simulation without them (:func:`apply_motion`, exact up to how the slices cut
the moved fruit). The other sources (range noise and its incidence effects, mixed pixels,
extrinsics, scan window, shapes) need a simulation; they are fixed at the profile's values.

The fit (:func:`fit`) minimises the standardised differences between simulated and thesis cell
means of ``|e_x|, |e_y|, |e_z|`` (Table 3-2, both methods) over a subset of cells (the
``alpha <= 0`` half for the held-out check) with optimistix's Levenberg-Marquardt;
:func:`posterior` samples the same likelihood (with weak priors) with emcee for credible
intervals. Random per-fruit / per-pose sources use common random numbers (fixed standard normal
draws scaled by the fitted std), so the objective is smooth.

Parameters (:data:`PARAMS`, all in M: ``x`` forward, ``y`` left, ``z`` up; angles in degrees):
``platform_rot_deg`` (3), ``platform_offset_mm`` (3), ``servo_bias_deg`` (alpha, beta),
``range_bias_mm``, ``range_bias_fruit_sd_mm``, ``mount_tilt_sd_deg``, ``mount_shift_mm``,
``mount_shift_sd_mm``,
``servo_sd_deg``. The mounting tilt pivots at the upper joint here (at the fruit's tip in the
simulator, 15 mm further: a difference of ``tilt x 15 mm``, 0.5 mm at 2 deg).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from . import frames
from ._errors import InputError

__all__ = [
    "PARAMS",
    "READINGS",
    "FitResult",
    "apply_motion",
    "cell_table",
    "fit",
    "held_out",
    "held_out_spread",
    "posterior",
    "replicate",
    "rmse_by_axis",
    "shares_from_cells",
    "signed_table",
    "thesis_cells",
]

#: (name, size, prior std) of the fitted parameters.
PARAMS: tuple[tuple[str, int, float], ...] = (
    ("platform_rot_deg", 3, 2.0),
    ("platform_offset_mm", 3, 10.0),
    ("servo_bias_deg", 2, 3.0),
    ("range_bias_mm", 1, 10.0),
    ("range_bias_fruit_sd_mm", 1, 5.0),
    ("mount_tilt_sd_deg", 1, 3.0),
    ("mount_shift_mm", 1, 20.0),
    ("mount_shift_sd_mm", 1, 5.0),
    ("servo_sd_deg", 1, 2.0),
)
_N = sum(n for _, n, _ in PARAMS)
#: Random-effect stds held fixed by :func:`fit` unless told otherwise (assumed values).
_DEFAULT_FIXED = {
    "range_bias_mm": 0.0,  # indistinguishable from the platform's x_M offset: that one takes it
    "range_bias_fruit_sd_mm": 3.0,
    "mount_tilt_sd_deg": 1.5,
    "mount_shift_sd_mm": 2.0,
    "servo_sd_deg": 0.5,
}
_SD_NAMES = ("range_bias_fruit_sd_mm", "mount_tilt_sd_deg", "mount_shift_sd_mm", "servo_sd_deg")
_AX = ("ex", "ey", "ez")


def _split(theta: jax.Array) -> dict[str, jax.Array]:
    out, i = {}, 0
    for name, n, _ in PARAMS:
        out[name] = theta[i : i + n] if n > 1 else theta[i]
        i += n
    return out


def pack(values: Mapping[str, Any]) -> np.ndarray:
    """Parameter vector from a mapping (missing names: 0)."""
    parts = []
    for name, n, _ in PARAMS:
        v = np.asarray(values.get(name, np.zeros(n) if n > 1 else 0.0), float).reshape(-1)
        if v.size != n:
            raise InputError(name, values.get(name), f"expected {n} values")
        parts.append(v)
    return np.concatenate(parts)


def unpack(theta: Any) -> dict[str, Any]:
    """Mapping of plain floats / tuples from a parameter vector."""
    d = _split(jnp.asarray(theta, jnp.float32))
    return {
        k: (tuple(float(x) for x in np.asarray(v)) if np.ndim(v) else float(v))
        for k, v in d.items()
    }


# -- signed errors ---------------------------------------------------------------------------


def signed_table(
    estimates: Iterable[Any], measurements: Mapping[str, Any], model: Any
) -> pd.DataFrame:
    """Per fitted estimate of an angle test: what :func:`apply_motion` needs (M, mm).

    Columns: ``measurement_id, method, fruit, alpha_deg, beta_deg, spin_deg, length_mm,
    est_{x,y,z}`` (cutting point, eq. 3-24), ``code_{x,y,z}`` (offset of the code's definition,
    :func:`pepperjax.evaluation.code_offset`), ``nom_{x,y,z}`` (eq. 3-25, P) and the nominal
    platform and links (``l1, l2, tip_offset, base_{x,y,z}``).
    """
    from .evaluation._truth import code_offset

    recs = []
    for est in estimates:
        if not est.fitted or est.cutting_point is None:
            continue
        m = measurements[est.measurement_id]
        md = dict(m.metadata or {})
        if "platform" not in md:
            continue
        p = frames.PlatformParams.coerce(md["platform"])
        extra = dict(m.truth.extra or {})
        nom = np.asarray(extra["cutting_point_platform_eq_3_25_mm"], float)
        off = code_offset(est.result, model)
        recs.append(
            dict(
                measurement_id=est.measurement_id,
                method=est.method,
                fruit=int(md.get("fruit_id", -1)),
                alpha_deg=float(md["alpha_deg"]),
                beta_deg=float(md["beta_deg"]),
                l1=p.l1,
                l2=p.l2,
                tip_offset=p.tip_offset,
                l3=float(md["platform"].get("l3", np.nan)),
                **{f"base_{a}": float(v) for a, v in zip("xyz", p.base, strict=True)},
                **{f"est_{a}": float(v) for a, v in zip("xyz", est.cutting_point, strict=True)},
                **{f"code_{a}": float(v) for a, v in zip("xyz", off, strict=True)},
                **{f"nom_{a}": float(v) for a, v in zip("xyz", nom, strict=True)},
            )
        )
    return pd.DataFrame(recs)


# -- the rigid motion of each fruit ------------------------------------------------------------


def _rx(a):
    c, s = jnp.cos(a), jnp.sin(a)
    z, o = jnp.zeros_like(a), jnp.ones_like(a)
    return jnp.stack([jnp.stack([o, z, z], -1), jnp.stack([z, c, -s], -1),
                      jnp.stack([z, s, c], -1)], -2)  # fmt: skip


def _ry(a):
    c, s = jnp.cos(a), jnp.sin(a)
    z, o = jnp.zeros_like(a), jnp.ones_like(a)
    return jnp.stack([jnp.stack([c, z, s], -1), jnp.stack([z, o, z], -1),
                      jnp.stack([-s, z, c], -1)], -2)  # fmt: skip


def _rz(a):
    c, s = jnp.cos(a), jnp.sin(a)
    z, o = jnp.zeros_like(a), jnp.ones_like(a)
    return jnp.stack([jnp.stack([c, -s, z], -1), jnp.stack([s, c, z], -1),
                      jnp.stack([z, z, o], -1)], -2)  # fmt: skip


def _link_frame(alpha, beta, l1, l2, tip_offset):
    """Top link rotation (P) and the upper joint (P) of the chain, table angles (rad)."""
    ey = jnp.array([0.0, 1.0, 0.0])
    rb = _rx(-beta)
    link = rb @ _rz(-alpha)
    upper = l1[..., None] * ey + l2[..., None] * (rb @ ey)
    return link, upper, tip_offset


@dataclass(frozen=True)
class _Data:
    """The arrays of a signed table (float32, one row per estimate)."""

    alpha: jax.Array
    beta: jax.Array
    l1: jax.Array
    l2: jax.Array
    base: jax.Array
    est: jax.Array
    code: jax.Array
    nom: jax.Array
    z_fruit: jax.Array  # (n, 4) per-fruit standard normals (range bias, tilt x, tilt z, shift)
    z_pose: jax.Array  # (n, 2) per-pose standard normals (servo alpha, beta)
    # the errors in the top link's frame on a pose grid, per row's fruit and method (``view``):
    # (n, n_beta, n_alpha, 3) for the estimate and the code offset; (n, 0, 0, 3) without a view
    view_est: jax.Array
    view_code: jax.Array
    view_beta: jax.Array  # (n_beta,) deg
    view_alpha: jax.Array  # (n_alpha,) deg

    @classmethod
    def of(cls, table: pd.DataFrame, seed: int = 0, view: pd.DataFrame | None = None) -> _Data:
        f32 = lambda c: jnp.asarray(table[c].to_numpy(float), jnp.float32)  # noqa: E731
        v3 = lambda p: jnp.asarray(table[[f"{p}_{a}" for a in "xyz"]].to_numpy(float),  # noqa: E731
                                   jnp.float32)  # fmt: skip
        fruits = table["draw" if "draw" in table else "fruit"].to_numpy(int)
        pose = (table["alpha_deg"].round().astype(int) * 1000
                + table["beta_deg"].round().astype(int)).to_numpy()  # fmt: skip
        zf = np.stack([np.random.default_rng([seed, int(f), 7]).standard_normal(4)
                       for f in fruits])  # fmt: skip
        zp = np.stack([np.random.default_rng([seed, int(f), int(p) + 100000, 8]).standard_normal(2)
                       for f, p in zip(fruits, pose, strict=True)])  # fmt: skip
        if view is None:
            ve = vc = np.zeros((len(table), 0, 0, 3))
            vb = va = np.zeros(0)
        else:
            ve, vc, vb, va = _view_grids(table, view)
        return cls(
            alpha=jnp.deg2rad(f32("alpha_deg")),
            beta=jnp.deg2rad(f32("beta_deg")),
            l1=f32("l1"),
            l2=f32("l2"),
            base=v3("base"),
            est=v3("est"),
            code=v3("code"),
            nom=v3("nom"),
            z_fruit=jnp.asarray(zf, jnp.float32),
            z_pose=jnp.asarray(zp, jnp.float32),
            view_est=jnp.asarray(ve, jnp.float32),
            view_code=jnp.asarray(vc, jnp.float32),
            view_beta=jnp.asarray(vb, jnp.float32),
            view_alpha=jnp.asarray(va, jnp.float32),
        )


def _link_errors(table: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Per row: the estimate's error and the code offset in the top link's frame (set pose)."""
    m2p = np.asarray(frames.M_TO_P, float)
    link, _, _ = _link_frame(jnp.deg2rad(jnp.asarray(table["alpha_deg"].to_numpy(float))),
                             jnp.deg2rad(jnp.asarray(table["beta_deg"].to_numpy(float))),
                             jnp.asarray(table["l1"].to_numpy(float)),
                             jnp.asarray(table["l2"].to_numpy(float)), 0.0)  # fmt: skip
    R0 = m2p.T @ np.asarray(link, float)  # link -> M
    v3 = lambda p: table[[f"{p}_{a}" for a in "xyz"]].to_numpy(float)  # noqa: E731
    true_m = v3("nom") @ m2p + v3("base")
    e = np.einsum("nji,nj->ni", R0, v3("est") - true_m)
    c = np.einsum("nji,nj->ni", R0, v3("code"))
    return e, c


def _view_grids(table: pd.DataFrame, view: pd.DataFrame):
    """The ``view`` table's link-frame errors on its (beta, alpha) grid for each row of ``table``
    (matched on method and fruit); a grid pose without a fitted estimate takes the nearest one
    of its beta row (else of the grid)."""
    vb = np.unique(view["beta_deg"].to_numpy(float))
    va = np.unique(view["alpha_deg"].to_numpy(float))
    e, c = _link_errors(view)
    grids = {}
    for (m, f), g in view.groupby(["method", "fruit"]):
        G = np.full((len(vb), len(va), 6), np.nan)
        ib = np.searchsorted(vb, g["beta_deg"].to_numpy(float))
        ia = np.searchsorted(va, g["alpha_deg"].to_numpy(float))
        G[ib, ia] = np.concatenate([e[g.index.to_numpy()], c[g.index.to_numpy()]], 1)
        for i in range(len(vb)):
            for j in range(len(va)):
                if np.isnan(G[i, j, 0]):
                    ok = np.where(~np.isnan(G[i, :, 0]))[0]
                    if ok.size:
                        G[i, j] = G[i, ok[np.argmin(np.abs(ok - j))]]
                    else:
                        okb = np.where(~np.isnan(G[:, j, 0]))[0]
                        G[i, j] = G[okb[np.argmin(np.abs(okb - i))], j]
        grids[(str(m), int(f))] = G
    keys = list(zip(table["method"].astype(str), table["fruit"].astype(int), strict=True))
    missing = sorted(set(keys) - set(grids))
    if missing:
        raise InputError("view", missing[:3], "no view rows for these (method, fruit)")
    G = np.stack([grids[k] for k in keys])
    return G[..., :3], G[..., 3:], vb, va


def _bilinear(G: jax.Array, xb: jax.Array, xa: jax.Array, b: jax.Array, a: jax.Array):
    """Per row: ``G[row]`` (n_beta, n_alpha, 3) at ``(b, a)`` (deg), linear inside the grid and
    extrapolated linearly past its edges."""
    ib = jnp.clip(jnp.searchsorted(xb, b) - 1, 0, xb.shape[0] - 2)
    ia = jnp.clip(jnp.searchsorted(xa, a) - 1, 0, xa.shape[0] - 2)
    fb = ((b - xb[ib]) / (xb[ib + 1] - xb[ib]))[:, None]
    fa = ((a - xa[ia]) / (xa[ia + 1] - xa[ia]))[:, None]
    r = jnp.arange(G.shape[0])
    return ((1 - fb) * (1 - fa) * G[r, ib, ia] + (1 - fb) * fa * G[r, ib, ia + 1]
            + fb * (1 - fa) * G[r, ib + 1, ia] + fb * fa * G[r, ib + 1, ia + 1])  # fmt: skip


jax.tree_util.register_pytree_node(
    _Data,
    lambda d: (tuple(getattr(d, f) for f in _Data.__dataclass_fields__), None),
    lambda _, xs: _Data(*xs),
)


def _motion_errors(theta: jax.Array, d: _Data, code: bool) -> jax.Array:
    """Signed errors (nominal P, mm) of every estimate with the rigid-motion sources ``theta``."""
    p = _split(theta)
    deg = jnp.pi / 180.0
    m_to_p = jnp.asarray(frames.M_TO_P, jnp.float32)
    # nominal (as simulated) and true top-link frames in M
    link0, up0, _ = _link_frame(d.alpha, d.beta, d.l1, d.l2, 0.0)
    sa = p["servo_bias_deg"][0] + p["servo_sd_deg"] * d.z_pose[:, 0]
    sb = p["servo_bias_deg"][1] + p["servo_sd_deg"] * d.z_pose[:, 1]
    link1, up1, _ = _link_frame(d.alpha + sa * deg, d.beta + sb * deg, d.l1, d.l2, 0.0)
    tilt = _rx(p["mount_tilt_sd_deg"] * d.z_fruit[:, 1] * deg) @ _rz(
        p["mount_tilt_sd_deg"] * d.z_fruit[:, 2] * deg
    )
    link1 = link1 @ tilt
    rot = p["platform_rot_deg"] * deg
    r_pm0 = m_to_p.T
    r_pm1 = _rz(rot[2]) @ _ry(rot[1]) @ _rx(rot[0]) @ m_to_p.T
    R0 = r_pm0 @ link0  # (n, 3, 3) link -> M
    R1 = r_pm1 @ link1
    o0 = jnp.einsum("ij,nj->ni", r_pm0, up0) + d.base  # upper joint in M
    shift = p["mount_shift_mm"] + p["mount_shift_sd_mm"] * d.z_fruit[:, 3]
    o1 = (
        jnp.einsum("ij,nj->ni", r_pm1, up1)
        + d.base
        + p["platform_offset_mm"]
        + shift[:, None] * R1[:, :, 1]  # slid along the link (y of the link frame)
    )
    dR = R1 @ jnp.swapaxes(R0, -1, -2)
    point = d.est + (d.code if code else 0.0)
    moved = jnp.einsum("nij,nj->ni", dR, point - o0) + o1
    if d.view_est.shape[1] > 0:  # the error the estimator makes at the TRUE pose, from the grid
        true_m = d.nom @ m_to_p + d.base
        e0 = jnp.einsum("nji,nj->ni", R0, point - true_m)
        bt, at = (d.beta + sb * deg) / deg, (d.alpha + sa * deg) / deg
        e1 = _bilinear(d.view_est + (d.view_code if code else 0.0), d.view_beta, d.view_alpha,
                       bt, at)  # fmt: skip
        moved = moved + jnp.einsum("nij,nj->ni", R1, e1 - e0)
    # range bias: the cloud moves along the (horizontal) beams to the fruit
    b = p["range_bias_mm"] + p["range_bias_fruit_sd_mm"] * d.z_fruit[:, 0]
    flat = moved * jnp.array([1.0, 1.0, 0.0])
    u = flat / jnp.linalg.norm(flat, axis=-1, keepdims=True)
    moved = moved + b[:, None] * u
    est_p = (moved - d.base) @ m_to_p.T  # nominal P (aligned nominal platform)
    return est_p - d.nom


def apply_motion(table: pd.DataFrame, values: Mapping[str, Any], *, code: bool = False,
                 seed: int = 0, view: pd.DataFrame | None = None) -> pd.DataFrame:  # fmt: skip
    """``table`` (:func:`signed_table`) with absolute errors ``ex_mm, ey_mm, ez_mm, total_mm``
    (and the signed ``sx_mm, sy_mm, sz_mm``: estimate minus truth) in nominal P under the
    rigid-motion sources ``values`` (names of :data:`PARAMS`) and the nominal truth; ``code``:
    the thesis code's cutting-point definition.

    ``view``: a signed table of the same fruits and methods on a pose grid (e.g. to +-60 deg).
    Without it the estimate's error moves with the fruit as it was at the set pose. With it the
    error (in the top link's frame) is read from the grid at the true servo angles (bilinear,
    linear past the grid's edges): a servo offset also changes what the sensor sees. The
    mounting tilt is not read from the grid (a rigid motion only)."""
    d = _Data.of(table, seed, view)
    signed = np.asarray(_motion_errors(jnp.asarray(pack(values), jnp.float32), d, code))
    e = np.abs(signed)
    keep = ["measurement_id", "method", "fruit", "alpha_deg", "beta_deg"]
    out = table[keep + (["draw"] if "draw" in table else [])].copy()
    for i, a in enumerate(_AX):
        out[f"{a}_mm"] = e[:, i]
        out[f"s{a[1]}_mm"] = signed[:, i]
    out["total_mm"] = np.linalg.norm(e, axis=1)
    out["status"] = "ok"
    return out


# -- cell statistics and the fit ---------------------------------------------------------------

#: How Table 3-2's per-axis columns are read. ``abs``: mean and std of ``|e|``; ``signed``:
#: ``|mean e|`` and std of the signed ``e`` (several cells read e.g. 1.0 +- 3.1 mm, hard to get
#: from ``|e|``). The total is ``|e|`` either way.
READINGS = ("abs", "signed")
_STATS = (*_AX, "total")


def _cells(table: pd.DataFrame) -> tuple[np.ndarray, list[tuple[str, float, float]]]:
    """Cell index per row and the cell keys ``(method, beta, alpha)``."""
    keys = list(table[["method", "beta_deg", "alpha_deg"]].itertuples(index=False, name=None))
    uniq = sorted(set(keys))
    pos = {k: i for i, k in enumerate(uniq)}
    return np.array([pos[k] for k in keys]), uniq


def replicate(table: pd.DataFrame, n_rep: int) -> pd.DataFrame:
    """``n_rep`` copies of a signed table, each with its own random-effect draws (column
    ``draw``): cell statistics of the random sources then average over ``n_rep`` realisations
    instead of learning one set of draws."""
    if n_rep < 1:
        raise InputError("n_rep", n_rep, "must be >= 1")
    fr = table["fruit"].to_numpy(int)
    return pd.concat([table.assign(draw=fr + 100003 * r) for r in range(n_rep)],
                     ignore_index=True)  # fmt: skip


def _signed_of(rows: pd.DataFrame) -> np.ndarray:
    """Signed errors (n, 3): ``s{x,y,z}_mm`` (:func:`apply_motion`) or ``cp - true`` (results)."""
    if "sx_mm" in rows:
        return rows[["sx_mm", "sy_mm", "sz_mm"]].to_numpy(float)
    if "cp_x" in rows:
        return (rows[["cp_x", "cp_y", "cp_z"]].to_numpy(float)
                - rows[["true_x", "true_y", "true_z"]].to_numpy(float))  # fmt: skip
    raise InputError("rows", list(rows.columns)[:8], "no signed errors (sx_mm or cp_x/true_x)")


def cell_table(rows: pd.DataFrame, reading: str = "abs") -> pd.DataFrame:
    """Long table of cell means / stds: ``method, beta_deg, alpha_deg, axis, mean, std, n``
    (``reading``: :data:`READINGS`; the total is always ``|e|``)."""
    if reading not in READINGS:
        raise InputError("reading", reading, f"expected one of {READINGS}")
    if "status" in rows:
        rows = rows[rows["status"] == "ok"]
    rows = rows.copy()
    if reading == "signed":
        s = _signed_of(rows)
        for i, a in enumerate(_AX):
            rows[f"{a}_mm"] = s[:, i]
    recs = []
    for (m, b, a), g in rows.groupby(["method", "beta_deg", "alpha_deg"]):
        for ax in _STATS:
            v = g[f"{ax}_mm"].to_numpy(float)
            mean = v.mean() if ax == "total" or reading == "abs" else abs(v.mean())
            recs.append(dict(method=m, beta_deg=b, alpha_deg=a, axis=ax, mean=mean,
                             std=v.std(ddof=1) if v.size > 1 else np.nan, n=v.size))  # fmt: skip
    return pd.DataFrame(recs)


def thesis_cells(thesis_32: pd.DataFrame) -> pd.DataFrame:
    """Table 3-2 (``table_3_2_angle_test.csv`` columns) as a long cell table."""
    recs = []
    for _, r in thesis_32.iterrows():
        for m, pre in (("affine", "aff"), ("rigid", "rig")):
            for ax in _STATS:
                recs.append(
                    dict(
                        method=m,
                        beta_deg=float(r["rot_beta_deg"]),
                        alpha_deg=float(r["rot_alpha_deg"]),
                        axis=ax,
                        mean=r[f"{pre}_{ax}_mean"],
                        std=r[f"{pre}_{ax}_std"],
                        n=10,
                    )
                )
    return pd.DataFrame(recs)


def shares_from_cells(
    cells: pd.DataFrame, limits: Iterable[float] = (25.0, 20.0, 15.0), axis: str = "total"
) -> pd.DataFrame:
    """Table 3-3 as Table 3-2's cells imply it: each cell's ``axis`` error a normal with the
    cell's mean and std (folded at 0), the share of the pooled cells under each limit.

    ``cells``: a long cell table (:func:`cell_table`, :func:`thesis_cells`); cells without a
    finite mean or std are left out. Mixing two tables (the means of one, the stds of the
    other) tells whether a difference in Table 3-3 comes from the cell means or the spread.

    Returns ``method, limit_mm, pct, n_cells`` (percent of the cells' measurements, equal
    weights: the angle test has the same number of fruits in every cell).
    """
    from scipy.stats import norm

    g = cells[(cells["axis"] == axis) & np.isfinite(cells["mean"]) & np.isfinite(cells["std"])]
    out = []
    for meth, c in g.groupby("method"):
        mu = c["mean"].to_numpy(float)
        sd = np.maximum(c["std"].to_numpy(float), 1e-9)
        for lim in limits:
            p = norm.cdf((lim - mu) / sd) - norm.cdf((-lim - mu) / sd)
            out.append(dict(method=meth, limit_mm=float(lim), pct=float(100 * p.mean()),
                            n_cells=len(c)))  # fmt: skip
    return pd.DataFrame(out)


def _targets(table, thesis_long, keep):
    """Per (cell, statistic): thesis mean and std, aligned with :func:`_cells` of ``table``
    (columns :data:`_STATS`; NaN where not kept or not in the thesis)."""
    idx, keys = _cells(table)
    th = thesis_long.set_index(["method", "beta_deg", "alpha_deg", "axis"])
    mean = np.full((len(keys), len(_STATS)), np.nan)
    sd = np.full((len(keys), len(_STATS)), np.nan)
    for i, (m, b, a) in enumerate(keys):
        for j, ax in enumerate(_STATS):
            k = (m, float(b), float(a), ax)
            if k in th.index and keep(m, b, a):
                mean[i, j] = th.loc[k, "mean"]
                sd[i, j] = th.loc[k, "std"]
    return idx, keys, mean, sd


def _residual_fn(table, thesis_long, keep, code, seed, model_sd, spread=False, reading="abs",
                 n_thesis=10, view=None):  # fmt: skip
    """Standardised residuals of the cell statistics. Means: sampling sd ``std / sqrt(n)`` and
    ``model_sd`` in quadrature; with ``spread`` also the cell stds (sampling sd
    ``std / sqrt(2 (n - 1))``, ``model_sd / 2`` in quadrature) and the total's mean and std."""
    if reading not in READINGS:
        raise InputError("reading", reading, f"expected one of {READINGS}")
    d = _Data.of(table, seed, view)
    idx, keys, mean, sd = _targets(table, thesis_long, keep)
    if not spread:  # the per-axis means only
        mean[:, 3] = np.nan
    n_cells = len(keys)
    counts = np.bincount(idx, minlength=n_cells).astype(np.float32)
    ok_m = np.isfinite(mean) & np.isfinite(sd)
    ok_s = np.isfinite(sd) & spread & (counts[:, None] > 1)
    w_m = np.where(ok_m, 1.0 / np.sqrt(np.where(ok_m, sd, 1.0) ** 2 / n_thesis + model_sd**2), 0)
    w_s = np.where(ok_s, 1.0 / np.sqrt(np.where(ok_s, sd, 1.0) ** 2 / (2.0 * (n_thesis - 1))
                                       + (model_sd / 2.0) ** 2), 0.0)  # fmt: skip
    idx_j = jnp.asarray(idx)
    wm, ws = jnp.asarray(w_m, jnp.float32), jnp.asarray(w_s, jnp.float32)
    tm = jnp.asarray(np.where(ok_m, mean, 0.0), jnp.float32)
    ts = jnp.asarray(np.where(ok_s, sd, 0.0), jnp.float32)
    cnt = jnp.asarray(np.maximum(counts, 1.0))[:, None]
    dof = jnp.asarray(np.maximum(counts - 1.0, 1.0))[:, None]
    signed = reading == "signed"

    def residuals(theta, _args=None):
        e = _motion_errors(theta, d, code)
        v = e if signed else jnp.sqrt(e**2 + 1e-6)  # smooth |e|
        v = jnp.concatenate([v, jnp.sqrt(jnp.sum(e**2, -1, keepdims=True) + 1e-6)], -1)
        m = jax.ops.segment_sum(v, idx_j, num_segments=n_cells) / cnt
        ss = jax.ops.segment_sum((v - m[idx_j]) ** 2, idx_j, num_segments=n_cells)
        s = jnp.sqrt(ss / dof + 1e-6)
        if signed:
            m = m.at[:, :3].set(jnp.sqrt(m[:, :3] ** 2 + 1e-2))  # smooth |mean e|
        r = [((m - tm) * wm).reshape(-1)]
        if spread:
            r.append(((s - ts) * ws).reshape(-1))
        return jnp.concatenate(r)

    return residuals, int(ok_m.sum() + ok_s.sum())


@dataclass(frozen=True)
class FitResult:
    """A fit of the rigid-motion sources: values, the objective, and the settings."""

    values: dict[str, Any]
    theta: np.ndarray
    chi2: float
    n_targets: int
    code: bool
    spread: bool = False
    reading: str = "abs"

    def profile_values(self) -> dict[str, Any]:
        """The values as :class:`~pepperjax.sim.profiles.RigProfile` fields (sds >= 0)."""
        v = dict(self.values)
        for k in _SD_NAMES:
            v[k] = abs(float(v[k]))
        return v


def fit(
    table: pd.DataFrame,
    thesis_long: pd.DataFrame,
    *,
    keep=lambda method, beta, alpha: alpha <= 0,
    code: bool = True,
    seed: int = 0,
    model_sd: float = 2.0,
    init: Mapping[str, Any] | None = None,
    fixed: Mapping[str, Any] | None = None,
    max_steps: int = 200,
    spread: bool = False,
    reading: str = "abs",
    n_rep: int = 1,
    view: pd.DataFrame | None = None,
) -> FitResult:
    """Least-squares fit (optimistix Levenberg-Marquardt) of :data:`PARAMS` to the thesis's
    cell statistics of the cells ``keep(method, beta, alpha)`` selects.

    Without ``spread``: the per-axis cell means only, the random-effect stds held at ``fixed``
    (their assumed sizes by default: fitted to means on one set of draws they learn the draws,
    not the rig). With ``spread``: the cell means and stds of every axis and of the total, the
    random-effect stds free (only ``range_bias_mm`` fixed, at 0, by default), over ``n_rep``
    realisations of the random effects (:func:`replicate`). ``model_sd`` (mm) is added in
    quadrature to each cell mean's sampling sd (thesis std / sqrt(10)): the discrepancy the
    rigid motions cannot explain. ``reading``: :data:`READINGS`. ``view``: as
    :func:`apply_motion` (the errors read at the true servo angles).
    """
    import optimistix as optx

    if fixed is None:
        fixed = {"range_bias_mm": 0.0} if spread else _DEFAULT_FIXED
    fixed = dict(fixed)
    if n_rep > 1:
        table = replicate(table, n_rep)
    residuals, n = _residual_fn(
        table, thesis_long, keep, code, seed, model_sd, spread, reading, view=view
    )
    names = [nm for nm, k, _ in PARAMS for _ in range(k)]
    free = np.array([nm not in fixed for nm in names])
    base = jnp.asarray(pack({**dict(init or {}), **fixed}), jnp.float32)
    sel = jnp.asarray(np.eye(_N)[:, free], jnp.float32)
    prior_sd = jnp.asarray(np.concatenate([[s] * k for _, k, s in PARAMS])[free], jnp.float32)

    def full(x):
        return base * jnp.asarray(~free, jnp.float32) + sel @ x

    def fn(x, args):
        return jnp.concatenate([residuals(full(x)), x / prior_sd])  # weak priors as residuals

    x0 = base[jnp.asarray(free)] + 1e-3
    sol = optx.least_squares(
        fn, optx.LevenbergMarquardt(rtol=1e-5, atol=1e-5), x0, max_steps=max_steps, throw=False
    )
    theta = np.asarray(full(sol.value), float)
    chi2 = float(jnp.sum(residuals(full(sol.value)) ** 2))
    return FitResult(unpack(theta), theta, chi2, n, code, spread, reading)


def posterior(
    table: pd.DataFrame,
    thesis_long: pd.DataFrame,
    start: FitResult,
    *,
    keep=lambda method, beta, alpha: alpha <= 0,
    seed: int = 0,
    model_sd: float = 2.0,
    n_walkers: int = 32,
    n_steps: int = 400,
    burn: int = 150,
    n_rep: int = 1,
) -> pd.DataFrame:
    """emcee samples of :data:`PARAMS` (Gaussian likelihood of :func:`fit` with ``start``'s
    settings, Gaussian priors); returns ``name, mean, q05, q50, q95`` per scalar parameter
    (sds as absolute values)."""
    import emcee

    if n_rep > 1:
        table = replicate(table, n_rep)
    residuals, _ = _residual_fn(table, thesis_long, keep, start.code, seed, model_sd,
                                start.spread, start.reading)  # fmt: skip
    prior_sd = np.concatenate([[s] * k for _, k, s in PARAMS])
    logp_j = jax.jit(lambda th: -0.5 * jnp.sum(residuals(th) ** 2))

    def logp(th):
        prior = 0.5 * float(np.sum((th / prior_sd) ** 2))
        return float(logp_j(jnp.asarray(th, jnp.float32))) - prior

    rng = np.random.default_rng(seed)
    p0 = start.theta + 0.05 * prior_sd * rng.standard_normal((n_walkers, _N))
    sampler = emcee.EnsembleSampler(n_walkers, _N, logp)
    sampler._random = np.random.mtrand.RandomState(seed)  # emcee's own generator, seeded
    sampler.run_mcmc(p0, n_steps, progress=False)
    chain = sampler.get_chain(discard=burn, flat=True)
    names = [f"{n}[{i}]" if k > 1 else n for n, k, _ in PARAMS for i in range(k)]
    sd_cols = [i for i, nm in enumerate(names) if nm in _SD_NAMES]
    chain[:, sd_cols] = np.abs(chain[:, sd_cols])
    q = np.quantile(chain, [0.05, 0.5, 0.95], axis=0)
    return pd.DataFrame(dict(name=names, mean=chain.mean(0), q05=q[0], q50=q[1], q95=q[2]))


def rmse_by_axis(
    rows: pd.DataFrame,
    thesis_long: pd.DataFrame,
    keep=lambda method, beta, alpha: alpha > 0,
    *,
    stat: str = "mean",
    reading: str = "abs",
) -> pd.DataFrame:
    """RMSE (mm) of the cell ``stat`` (``mean`` or ``std``) of ``rows`` against the thesis's,
    per method and axis, over the cells ``keep`` selects: ``method, axis, rmse_mm, n_cells``."""
    if stat not in ("mean", "std"):
        raise InputError("stat", stat, "expected mean or std")
    ours = cell_table(rows, reading)
    m = ours.merge(thesis_long, on=["method", "beta_deg", "alpha_deg", "axis"],
                   suffixes=("", "_thesis"))  # fmt: skip
    m = m[[keep(a, b, c) for a, b, c in zip(m["method"], m["beta_deg"], m["alpha_deg"],
                                            strict=True)]]  # fmt: skip
    m = m[np.isfinite(m[f"{stat}_thesis"]) & np.isfinite(m[stat])]
    out = []
    for (meth, ax), g in m.groupby(["method", "axis"]):
        d = g[stat] - g[f"{stat}_thesis"]
        out.append(dict(method=meth, axis=ax, rmse_mm=float(np.sqrt(np.mean(d**2))),
                        n_cells=len(g)))  # fmt: skip
    return pd.DataFrame(out)


def held_out(
    table: pd.DataFrame, thesis_long: pd.DataFrame, *, seed: int = 0, model_sd: float = 2.0
) -> tuple[dict[bool, FitResult], pd.DataFrame]:
    """Fit on the ``alpha <= 0`` cells with each cutting-point definition, predict ``alpha > 0``.

    Returns the fits (keyed by ``code``) and a table ``definition, values, method, axis,
    rmse_mm, n_cells`` of the held-out RMSE of cell means, for the fitted values and for none
    (``values = "none"``: the rigid-motion sources at 0).
    """
    fits, recs = {}, []
    held = lambda m, b, a: a > 0  # noqa: E731
    for code in (False, True):
        res = fit(table, thesis_long, code=code, seed=seed, model_sd=model_sd)
        fits[code] = res
        for label, v in (("fitted", res.values), ("none", {})):
            r = rmse_by_axis(apply_motion(table, v, code=code, seed=seed), thesis_long, held)
            r.insert(0, "values", label)
            r.insert(0, "definition", "code" if code else "axis")
            recs.append(r)
    return fits, pd.concat(recs, ignore_index=True)


def held_out_spread(
    table: pd.DataFrame,
    thesis_long: pd.DataFrame,
    start: Mapping[str, Any],
    *,
    code: bool = True,
    reading: str = "abs",
    seed: int = 0,
    n_rep: int = 8,
    model_sd: float = 2.0,
) -> tuple[FitResult, pd.DataFrame]:
    """Fit means and spreads (:func:`fit` with ``spread``) on the ``alpha <= 0`` cells from
    ``start`` (e.g. the profile's values), predict the ``alpha > 0`` cells.

    Returns the fit and a table ``values, stat, method, axis, rmse_mm, n_cells`` of held-out
    RMSEs of cell means and stds for ``fitted`` and for ``start`` (over ``n_rep`` realisations
    of the random effects, drawn apart from the fit's: seed ``seed + 1``).
    """
    res = fit(table, thesis_long, code=code, seed=seed, model_sd=model_sd, spread=True,
              reading=reading, n_rep=n_rep, init=start)  # fmt: skip
    rep = replicate(table, n_rep)
    held = lambda m, b, a: a > 0  # noqa: E731
    recs = []
    for label, v in (("fitted", res.values), ("start", dict(start))):
        rows = apply_motion(rep, v, code=code, seed=seed + 1)
        for stat in ("mean", "std"):
            r = rmse_by_axis(rows, thesis_long, held, stat=stat, reading=reading)
            r.insert(0, "stat", stat)
            r.insert(0, "values", label)
            recs.append(r)
    return res, pd.concat(recs, ignore_index=True)
