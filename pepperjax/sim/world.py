"""Scenes of fruits, leaves and stems in the measurement frame M, and sphere-traced ray casting.

A :class:`Scene` holds three batches (stacked pytrees, counts static): fruits
(:class:`~pepperjax.sim.fruits.Fruit`), leaves (:class:`Leaf`, thin curved elliptic discs) and
stems (:class:`Capsule`, including each fruit's peduncle). Everything is in M, mm.

Ray casting (:meth:`Scene.raycast`) is sphere tracing on Lipschitz-bounded SDFs:

* every object has a bounding ellipsoid; per ray, the analytic ray/ellipsoid intervals pick the
  nearest ``n_candidates`` objects of each kind by entry distance (objects beyond those, whose
  bound the ray also crosses, are ignored: with the defaults 2 fruits, 4 leaves, 2 stems);
* marching starts at the nearest entry and stops at a hit (``|sdf| < eps``), past the last
  exit, past ``max_dist_mm`` or after ``max_steps``; within 1 mm of a surface it takes secant
  steps on its last two samples (clamped to ``4 |sdf| + 0.5`` mm), and two final Newton steps
  along the ray make ``t`` exact to ~``eps`` even on grazing rays;
* rays are processed in chunks (``lax.map``); a chunk stops as soon as all its rays are done;
* only the rays that may hit something are marched (a conservative test: the bounds inflated
  by 0.1 % + 0.5 mm, and near a stem's segment or a fruit's containing cylinder), in coherent
  order (a Morton curve), packed into fixed blocks; every other ray gets the no-hit values,
  which is what marching it gives. A ray's
  result does not depend on the other rays of its chunk or on the number of chunks per call
  (the compiled chunk is the same), so the packing changes no bit of the hits
  (``tests/test_twin_speed.py``).

Under jit, shapes are static; the same code runs on a GPU.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from .._errors import InputError
from .fruits import Fruit, stack

__all__ = ["KIND_FRUIT", "KIND_LEAF", "KIND_NONE", "KIND_STEM", "Capsule", "Hit", "Leaf", "Scene"]

KIND_NONE, KIND_FRUIT, KIND_LEAF, KIND_STEM = 0, 1, 2, 3
_F32 = jnp.float32


def _f32(x) -> Array:
    return jnp.asarray(x, dtype=_F32)


# ----------------------------------------------------------------------------------------------
# primitives


class Capsule(eqx.Module):
    """A capsule (stem, peduncle) from ``a`` to ``b`` with ``radius``, mm in M. Exact SDF."""

    a: Float[Array, "*b 3"] = eqx.field(converter=_f32)
    b: Float[Array, "*b 3"] = eqx.field(converter=_f32)
    radius: Float[Array, "*b"] = eqx.field(converter=_f32)

    def sdf_point(self, p: Float[Array, " 3"]) -> Float[Array, ""]:
        ab = self.b - self.a
        h = jnp.clip(jnp.dot(p - self.a, ab) / jnp.maximum(jnp.dot(ab, ab), 1e-12), 0.0, 1.0)
        v = p - self.a - h * ab
        return jnp.sqrt(jnp.dot(v, v) + 1e-12) - self.radius

    def bounding_ellipsoid(self):
        c = 0.5 * (self.a + self.b)
        ab = self.b - self.a
        half = 0.5 * jnp.linalg.norm(ab)
        z = ab / jnp.maximum(2 * half, 1e-9)
        R = _frame_from_z(z)
        r = self.radius * np.sqrt(2.0) + 0.5
        return c, R, jnp.stack([r, r, (half + self.radius) * np.sqrt(2.0) + 0.5])


class Leaf(eqx.Module):
    """A leaf: a thin elliptic disc bent into a paraboloid, mm in M.

    Local frame ``(u, v, w)`` = columns of ``R``; ``w`` is the leaf normal. The mid-surface is
    ``w = (cu u^2 + cv v^2) / 2`` over the ellipse ``(u/a)^2 + (v/b)^2 <= 1``; ``half_thickness``
    either side. The SDF is exact for a flat circular disc and a Lipschitz-scaled lower bound
    otherwise.
    """

    centre: Float[Array, "*b 3"] = eqx.field(converter=_f32)
    R: Float[Array, "*b 3 3"] = eqx.field(converter=_f32)
    a: Float[Array, "*b"] = eqx.field(converter=_f32)
    b: Float[Array, "*b"] = eqx.field(converter=_f32)
    half_thickness: Float[Array, "*b"] = eqx.field(converter=_f32, default=0.25)
    cu: Float[Array, "*b"] = eqx.field(converter=_f32, default=0.0)
    cv: Float[Array, "*b"] = eqx.field(converter=_f32, default=0.0)

    @property
    def lipschitz(self) -> Float[Array, ""]:
        # ||J|| of p -> (f2d, w') with |grad f2d| <= 1, grad w' = (-cu u, -cv v, 1), |.| <= m
        m2 = (self.cu * self.a) ** 2 + (self.cv * self.b) ** 2
        return jnp.sqrt(1.0 + 0.5 * m2 + jnp.sqrt(0.25 * m2 * m2 + m2))

    def sdf_point(self, p: Float[Array, " 3"]) -> Float[Array, ""]:
        q = self.R.T @ (p - self.centre)
        u = jnp.clip(q[0], -self.a, self.a)
        v = jnp.clip(q[1], -self.b, self.b)
        w = q[2] - 0.5 * (self.cu * u * u + self.cv * v * v)
        mn = jnp.minimum(self.a, self.b)
        e = jnp.sqrt((q[0] / self.a) ** 2 + (q[1] / self.b) ** 2 + 1e-20)
        f2d = (e - 1.0) * mn  # 1-Lipschitz lower bound of the 2D ellipse distance
        dz = jnp.abs(w) - self.half_thickness
        o2 = jnp.maximum(f2d, 0.0) ** 2 + jnp.maximum(dz, 0.0) ** 2
        outside = jnp.where(o2 > 0, jnp.sqrt(jnp.where(o2 > 0, o2, 1.0)), 0.0)  # NaN-free grad
        return (outside + jnp.minimum(jnp.maximum(f2d, dz), 0.0)) / self.lipschitz

    def bounding_ellipsoid(self):
        sag = 0.5 * (jnp.abs(self.cu) * self.a**2 + jnp.abs(self.cv) * self.b**2)
        # offset the box centre to the middle of the sag
        sgn = jnp.sign(self.cu * self.a**2 + self.cv * self.b**2)
        c = self.centre + self.R[:, 2] * (0.5 * sag * sgn)
        hw = 0.5 * sag + self.half_thickness + 0.5
        s3 = np.sqrt(3.0)
        return c, self.R, jnp.stack([(self.a + 0.5) * s3, (self.b + 0.5) * s3, hw * s3])


def _frame_from_z(z: Array) -> Array:
    """A rotation whose third column is the unit vector ``z``."""
    helper = jnp.where(jnp.abs(z[0]) < 0.9, jnp.array([1.0, 0, 0]), jnp.array([0, 1.0, 0]))
    x = jnp.cross(helper, z)
    x = x / jnp.linalg.norm(x)
    y = jnp.cross(z, x)
    return jnp.stack([x, y, z], axis=1)


def _ray_ellipsoid(o, d, c, R, axes):
    """Entry/exit distances of the ray ``o + t d`` through an ellipsoid; (inf, -inf) on a miss."""
    oo = (R.T @ (o - c)) / axes
    dd = (R.T @ d) / axes
    A = jnp.dot(dd, dd)
    B = jnp.dot(oo, dd)
    C = jnp.dot(oo, oo) - 1.0
    disc = B * B - A * C
    sq = jnp.sqrt(jnp.maximum(disc, 0.0))
    t0 = (-B - sq) / A
    t1 = (-B + sq) / A
    ok = (disc > 0) & (t1 > 0)
    return jnp.where(ok, jnp.maximum(t0, 0.0), jnp.inf), jnp.where(ok, t1, -jnp.inf)


# ----------------------------------------------------------------------------------------------
# scene


class Hit(NamedTuple):
    """Result of :meth:`Scene.raycast` for R rays.

    t : (R,) distance along the unit ray, mm (inf where no hit); hit : (R,) bool;
    kind : (R,) int32 (0 none, 1 fruit, 2 leaf, 3 stem); index : (R,) int32 (index of the object
    within its kind, -1 none); normal : (R, 3) unit outward surface normal (0 where no hit).
    """

    t: Float[Array, " R"]
    hit: Bool[Array, " R"]
    kind: Int[Array, " R"]
    index: Int[Array, " R"]
    normal: Float[Array, "R 3"]


def _count(batch) -> int:
    if batch is None:
        return 0
    return int(jax.tree.leaves(batch)[0].shape[0])


def _stack_any(items):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *items)


class Scene(eqx.Module):
    """Fruits, leaves and stems in M (each a stacked batch or None).

    Build with :meth:`Scene.build`. Fruit ``i`` of the batch is ``index = i`` in :class:`Hit`
    and in rendered labels (``i + 1``). Stems are the explicit stems first, then (with
    ``peduncles=True``) one peduncle per fruit, in fruit order.
    """

    fruits: Fruit | None
    leaves: Leaf | None
    stems: Capsule | None

    @classmethod
    def build(
        cls,
        fruits: Sequence[Fruit] = (),
        leaves: Sequence[Leaf] = (),
        stems: Sequence[Capsule] = (),
        *,
        peduncles: bool = True,
    ) -> Scene:
        """A scene from lists of single objects (a batched :class:`Fruit` is accepted too)."""
        if isinstance(fruits, Fruit):
            fr = fruits if fruits.length.ndim == 1 else stack([fruits])
        else:
            fr = stack(list(fruits)) if len(fruits) else None
        caps = list(stems)
        if peduncles and fr is not None:
            a, b, r = jax.vmap(lambda f: f.stem_segment())(fr)
            caps += [Capsule(a[i], b[i], r[i]) for i in range(a.shape[0])]
        lv = _stack_any(list(leaves)) if len(leaves) else None
        st = _stack_any(caps) if caps else None
        return cls(fr, lv, st)

    @property
    def n_fruits(self) -> int:
        return _count(self.fruits)

    @property
    def n_leaves(self) -> int:
        return _count(self.leaves)

    @property
    def n_stems(self) -> int:
        return _count(self.stems)

    def _kinds(self):
        return [
            (k, b)
            for k, b in (
                (KIND_FRUIT, self.fruits),
                (KIND_LEAF, self.leaves),
                (KIND_STEM, self.stems),
            )
            if b is not None
        ]

    def sdf_kinds(self, points: Float[ArrayLike, "N 3"]) -> dict[int, Float[Array, "N K"]]:
        """SDF of every object per kind: ``{kind: (N, n_kind)}``."""
        pts = jnp.asarray(points, _F32)
        out = {}
        for k, b in self._kinds():
            out[k] = jax.vmap(lambda p, b=b: jax.vmap(lambda o: o.sdf_point(p))(b))(pts)
        return out

    def sdf(self, points: ArrayLike) -> Float[Array, " N"]:
        """Signed distance (lower bound) of the union of all objects, mm; inf for an empty scene."""
        pts = jnp.asarray(points, _F32)
        if pts.ndim != 2 or pts.shape[1] != 3:
            raise InputError("points", pts, f"expected shape (N, 3), got {pts.shape}")
        return _scene_sdf(self, pts)

    def raycast(
        self,
        origins: ArrayLike,
        dirs: ArrayLike,
        *,
        max_dist_mm: float = 1500.0,
        max_steps: int = 96,
        eps: float = 0.01,
        n_candidates: tuple[int, int, int] = (2, 4, 2),
        chunk: int = 512,
        block: int = 8192,
    ) -> Hit:
        """First intersection of each ray with the scene (sphere tracing).

        Parameters
        ----------
        origins, dirs : array_like, shape (R, 3)
            Ray origins (mm) and directions in M (normalized here).
        max_dist_mm : float
            No hits farther than this.
        max_steps : int
            Sphere-tracing steps per ray (static).
        eps : float
            Hit threshold on the SDF, mm (hits have ``|sdf| < eps``).
        n_candidates : (int, int, int)
            Objects per kind (fruits, leaves, stems) marched per ray, nearest bound first.
        chunk : int
            Rays per chunk; a chunk ends when all its rays are done.
        block : int
            Marched rays per compiled call (padded); 0 for one call of all R rays, unsorted.

        Returns
        -------
        Hit
        """
        o = jnp.asarray(origins, _F32)
        d = jnp.asarray(dirs, _F32)
        if o.ndim != 2 or o.shape[1] != 3:
            raise InputError("origins", o, f"expected shape (R, 3), got {o.shape}")
        if d.shape != o.shape:
            raise InputError("dirs", d, f"expected shape {o.shape}, got {d.shape}")
        n = o.shape[0]
        if n == 0 or not self._kinds():
            return Hit(
                jnp.full(n, jnp.inf, _F32),
                jnp.zeros(n, bool),
                jnp.zeros(n, jnp.int32),
                jnp.full(n, -1, jnp.int32),
                jnp.zeros((n, 3), _F32),
            )
        chunk = int(min(chunk, max(256, -(-n // 256) * 256)))
        # max_dist is traced (one program for the camera's and the scanner's ranges)
        max_dist = jnp.asarray(max_dist_mm, _F32)
        args = (max_dist, int(max_steps), float(eps), tuple(int(c) for c in n_candidates))
        if n <= chunk or block <= 0:
            return _raycast(self, o, d, *args, chunk)
        # Only the rays that may hit something are marched (:func:`_may_hit`); the others get
        # the no-hit values (exactly what marching them returns). They are marched in coherent order
        # (a Morton curve of a point 500 mm down each ray: a chunk's rays pass the same objects
        # and end together), packed into fixed-size blocks (one compiled program serves every
        # ray count); a ray's hit is the same bits whatever its chunk companions.
        idx = np.flatnonzero(np.asarray(_may_hit(self, o, d, max_dist)))
        out = Hit(  # the no-hit values
            np.full(n, np.inf, np.float32), np.zeros(n, bool), np.zeros(n, np.int32),
            np.full(n, -1, np.int32), np.zeros((n, 3), np.float32),
        )  # fmt: skip
        if idx.size:
            o_np, d_np = np.asarray(o), np.asarray(d)
            code = np.asarray(_morton_code(o, d))  # all rays: one compiled shape per ray count
            idx = idx[np.argsort(code[idx], kind="stable")]
            blk = -(-int(block) // chunk) * chunk
            for s in range(0, idx.size, blk):
                sel = idx[s : s + blk]
                m = sel.size
                ob = np.concatenate([o_np[sel], np.full((blk - m, 3), 1e7, np.float32)])
                pad_d = np.tile(np.float32([[0.0, 0.0, 1.0]]), (blk - m, 1))
                db = np.concatenate([d_np[sel], pad_d])
                h = _raycast(self, jnp.asarray(ob), jnp.asarray(db), *args, chunk)
                for dst, src in zip(out, h, strict=True):
                    dst[sel] = np.asarray(src)[:m]
        return Hit(*(jnp.asarray(x) for x in out))

    def only(
        self, fruits: Sequence[int] = (), leaves: Sequence[int] = (), stems: Sequence[int] = ()
    ) -> Scene:
        """The same scene (same shapes, so the same compiled ray caster) with every object not
        listed moved 1e6 mm away, out of sight."""
        far = jnp.asarray([0.0, 0.0, -1.0e6], _F32)

        def move(x, idx, n):
            keep = np.zeros(n, bool)
            keep[list(idx)] = True
            return jnp.where(jnp.asarray(keep)[:, None], x, x + far)

        fr, lv, st = self.fruits, self.leaves, self.stems
        if fr is not None:
            fr = eqx.tree_at(lambda f: f.t, fr, move(fr.t, fruits, self.n_fruits))
        if lv is not None:
            lv = eqx.tree_at(lambda f: f.centre, lv, move(lv.centre, leaves, self.n_leaves))
        if st is not None:
            st = eqx.tree_at(
                lambda f: (f.a, f.b),
                st,
                (move(st.a, stems, self.n_stems), move(st.b, stems, self.n_stems)),
            )
        return Scene(fr, lv, st)


def _spread_bits(v: Array) -> Array:
    """Insert two zero bits between the low 10 bits of ``v`` (uint32), for Morton codes."""
    v = v & 0x3FF
    v = (v | (v << 16)) & 0x030000FF
    v = (v | (v << 8)) & 0x0300F00F
    v = (v | (v << 4)) & 0x030C30C3
    return (v | (v << 2)) & 0x09249249


@jax.jit
def _morton_code(o: Array, d: Array) -> Array:
    """3D Morton code of ``o + 500 d`` on a 1024^3 grid over the rays' bounding box."""
    q = o + 500.0 * d / jnp.linalg.norm(d, axis=1, keepdims=True)
    lo, hi = q.min(axis=0), q.max(axis=0)
    g = jnp.clip((q - lo) / jnp.maximum(hi - lo, 1e-6) * 1023.0, 0, 1023).astype(jnp.uint32)
    return _spread_bits(g[:, 0]) | (_spread_bits(g[:, 1]) << 1) | (_spread_bits(g[:, 2]) << 2)


def _line_segment_dist(o, d, a, b):
    """Distance between the lines ``o + t d`` (unit ``d``; (R, 3) as 3 (R, 1) columns) and the
    segments ``a b`` ((K, 3) as 3 (1, K) rows): (R, K)."""
    w0 = [a[k] - o[k] for k in range(3)]
    u = [b[k] - a[k] for k in range(3)]
    w0d = w0[0] * d[0] + w0[1] * d[1] + w0[2] * d[2]
    ud = u[0] * d[0] + u[1] * d[1] + u[2] * d[2]
    w0 = [w0[k] - w0d * d[k] for k in range(3)]  # components across the line
    w1 = [u[k] - ud * d[k] for k in range(3)]
    n1 = w1[0] * w1[0] + w1[1] * w1[1] + w1[2] * w1[2]
    s = -(w0[0] * w1[0] + w0[1] * w1[1] + w0[2] * w1[2]) / jnp.maximum(n1, 1e-12)
    s = jnp.clip(s, 0.0, 1.0)
    r = [w0[k] + s * w1[k] for k in range(3)]
    return jnp.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])


@jax.jit
def _may_hit(scene: Scene, o: Array, d: Array, max_dist: Array) -> Array:
    """Rays that may hit something: a superset of the rays whose cast returns a hit.

    A hit on an object needs the ray to enter the object's bound within ``max_dist`` (tested
    with the bounds inflated by 0.1 % + 0.5 mm, far beyond float32 rounding) and to pass near
    the object itself: within ``radius + 1 mm`` of a stem's segment (its SDF is exact and a
    hit has ``|sdf| < eps``), within ``1.05 max_radius + 1.5 mm`` of a fruit's axis segment
    (the cylinder of :attr:`~pepperjax.sim.fruits.Fruit.max_radius` contains the body).
    Leaves are tested by their bound only. Every other ray's cast gives the no-hit values."""
    d = d / jnp.linalg.norm(d, axis=1, keepdims=True)
    oc = [o[:, k, None] for k in range(3)]
    dc = [d[:, k, None] for k in range(3)]
    may = jnp.zeros(o.shape[0], bool)
    for kind, b in scene._kinds():
        c, R, ax = jax.vmap(lambda x: x.bounding_ellipsoid())(b)
        A = jnp.swapaxes(R, 1, 2) / (ax * 1.001 + 0.5)[:, :, None]  # (K, 3, 3): R^T / axes
        # structure of arrays, (R, K) per component: broadcasts fuse into one loop on CPU
        rel = [oc[k] - c[None, :, k] for k in range(3)]
        oo = [sum(A[None, :, i, k] * rel[k] for k in range(3)) for i in range(3)]
        dd = [sum(A[None, :, i, k] * dc[k] for k in range(3)) for i in range(3)]
        qa = dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2]
        qb = oo[0] * dd[0] + oo[1] * dd[1] + oo[2] * dd[2]
        qc = oo[0] * oo[0] + oo[1] * oo[1] + oo[2] * oo[2] - 1.0
        disc = qb * qb - qa * qc
        sq = jnp.sqrt(jnp.maximum(disc, 0.0))
        t0 = (-qb - sq) / qa
        t1 = (-qb + sq) / qa
        near = (disc > 0) & (t1 > 0) & (jnp.maximum(t0, 0.0) <= max_dist + 1.0)
        if kind == KIND_STEM:
            seg = _line_segment_dist(oc, dc, [b.a[None, :, k] for k in range(3)],
                                     [b.b[None, :, k] for k in range(3)])  # fmt: skip
            near = near & (seg <= b.radius[None, :] + 1.0)
        elif kind == KIND_FRUIT:
            top = b.t + b.R[:, :, 2] * b.length[:, None]
            seg = _line_segment_dist(oc, dc, [b.t[None, :, k] for k in range(3)],
                                     [top[None, :, k] for k in range(3)])  # fmt: skip
            near = near & (seg <= 1.05 * b.max_radius[None, :] + 1.5)
        may = may | jnp.any(near, axis=1)
    return may


@eqx.filter_jit
def _scene_sdf(scene: Scene, pts: Array) -> Array:
    d = jnp.full(pts.shape[0], jnp.inf, _F32)
    for v in scene.sdf_kinds(pts).values():
        d = jnp.minimum(d, v.min(axis=1))
    return d


def _select(batch, m: int, o, d, prep):
    """Nearest ``m`` objects of ``batch`` by bound entry: (``prep[idx]``, idx, t_in, t_out)."""
    c, R, ax = jax.vmap(lambda b: b.bounding_ellipsoid())(batch)
    t0, t1 = jax.vmap(_ray_ellipsoid, in_axes=(None, None, 0, 0, 0))(o, d, c, R, ax)
    n = t0.shape[0]
    m = min(m, n)
    neg, idx = jax.lax.top_k(-t0, m)
    objs = jax.tree.map(lambda x: x[idx], prep)
    return objs, idx, -neg, t1[idx]


@eqx.filter_jit
def _raycast(scene: Scene, o, d, max_dist, max_steps, eps, n_cand, chunk) -> Hit:
    near = 1.0  # mm: secant phase
    n = o.shape[0]
    d = d / jnp.linalg.norm(d, axis=1, keepdims=True)
    n_pad = -(-n // chunk) * chunk
    o_p = jnp.concatenate([o, jnp.full((n_pad - n, 3), 1e7, _F32)]).reshape(-1, chunk, 3)
    d_p = jnp.concatenate([d, jnp.tile(jnp.array([[0.0, 0.0, 1.0]], _F32), (n_pad - n, 1))])
    d_p = d_p.reshape(-1, chunk, 3)
    kinds = [(k, b, b.prepared() if k == KIND_FRUIT else b) for k, b in scene._kinds()]
    cand_m = {KIND_FRUIT: n_cand[0], KIND_LEAF: n_cand[1], KIND_STEM: n_cand[2]}

    def per_ray_setup(oi, di):
        sel = [(k, *_select(b, cand_m[k], oi, di, prep)) for k, b, prep in kinds]
        t_in = jnp.min(jnp.concatenate([s[3] for s in sel]))
        t_out = jnp.max(jnp.concatenate([s[4] for s in sel]))
        objs = tuple(s[1] for s in sel)
        valid = jnp.concatenate([jnp.isfinite(s[3]) for s in sel])
        kind = jnp.concatenate([jnp.full(s[2].shape, s[0], jnp.int32) for s in sel])
        index = jnp.concatenate([s[2].astype(jnp.int32) for s in sel])
        return objs, valid, kind, index, t_in, jnp.minimum(t_out, max_dist)

    def union(objs, valid, p):
        vals = jnp.concatenate([jax.vmap(lambda ob: ob.sdf_point(p))(ob) for ob in objs])
        return jnp.where(valid, vals, jnp.inf)

    def trace_chunk(args):
        oc, dc = args
        objs, valid, kind, index, t_in, t_out = jax.vmap(per_ray_setup)(oc, dc)
        active0 = jnp.isfinite(t_in) & (t_in <= t_out)
        t = jnp.where(active0, t_in, 0.0)

        def dist(t):
            p = oc + t[:, None] * dc
            return jax.vmap(lambda ob, v, pi: union(ob, v, pi).min())(objs, valid, p)

        def cond(state):
            return (state[0] < max_steps) & ~jnp.all(state[-1])

        def body(state):
            # sphere tracing far from surfaces; within ``near`` of one, secant steps on the
            # last two samples (superlinear at hits, clamped to 4 |f| + 0.5 mm so a ray that
            # only grazes a surface moves on); converged when |f| < eps
            i, t, t_prev, f_prev, done = state
            f = dist(t)
            hit_now = jnp.abs(f) < eps
            slope = (f - f_prev) / jnp.where(t != t_prev, t - t_prev, 1.0)
            use_sec = (f < near) & (slope < -1e-3) & jnp.isfinite(f_prev)
            sec = jnp.clip(-f / jnp.where(use_sec, slope, -1.0), -4 * jnp.abs(f) - 0.5,
                           4 * jnp.abs(f) + 0.5)  # fmt: skip
            plain = jnp.where(f >= 0, jnp.maximum(f, 0.05 * eps), f)
            step = jnp.where(use_sec, sec, plain)
            stop = done | hit_now
            t_new = jnp.where(stop, t, t + step)
            done_new = stop | (t_new > t_out)
            return i + 1, t_new, jnp.where(stop, t_prev, t), jnp.where(stop, f_prev, f), done_new

        inf = jnp.full(t.shape, jnp.inf, _F32)
        init = (jnp.int32(0), t, t, inf, ~active0)
        t = jax.lax.while_loop(cond, body, init)[1]

        # two Newton steps along the ray: converged points are within eps of the surface, but
        # on grazing rays t itself can still be off by eps / cos(incidence)
        def newton(t, _):
            f, df = jax.jvp(dist, (t,), (jnp.ones_like(t),))
            tn = t - f / jnp.minimum(df, -0.05)
            ok = (df < -0.05) & (jnp.abs(f) < eps) & (jnp.abs(tn - t) < 2.0)
            return jnp.where(ok, tn, t), None

        t = jax.lax.scan(newton, t, None, length=2)[0]
        p = oc + t[:, None] * dc
        vals = jax.vmap(union)(objs, valid, p)  # (C, K)
        best = jnp.argmin(vals, axis=1)
        dmin = jnp.take_along_axis(vals, best[:, None], axis=1)[:, 0]
        hit = active0 & (jnp.abs(dmin) < eps) & (t <= t_out) & (t >= 0)

        def grad_one(ob, v, pi, bi):
            return jax.grad(lambda q: union(ob, v, q)[bi])(pi)

        g = jax.vmap(grad_one)(objs, valid, p, best)
        nrm = g / jnp.maximum(jnp.linalg.norm(g, axis=1, keepdims=True), 1e-12)
        k = jnp.take_along_axis(kind, best[:, None], axis=1)[:, 0]
        ix = jnp.take_along_axis(index, best[:, None], axis=1)[:, 0]
        return (
            jnp.where(hit, t, jnp.inf),
            hit,
            jnp.where(hit, k, KIND_NONE).astype(jnp.int32),
            jnp.where(hit, ix, -1).astype(jnp.int32),
            jnp.where(hit[:, None], nrm, 0.0),
        )

    def empty(args):
        c = args[0].shape[0]
        return (
            jnp.full(c, jnp.inf, _F32),
            jnp.zeros(c, bool),
            jnp.zeros(c, jnp.int32),
            jnp.full(c, -1, jnp.int32),
            jnp.zeros((c, 3), _F32),
        )

    def chunk_fn(args):
        # a chunk whose rays all miss every bound skips marching and post-processing
        oc, dc = args
        any_bound = jnp.any(jax.vmap(lambda oi, di: per_ray_setup(oi, di)[4])(oc, dc) < jnp.inf)
        return jax.lax.cond(any_bound, trace_chunk, empty, args)

    t, hit, kind, index, normal = jax.lax.map(chunk_fn, (o_p, d_p))
    return Hit(
        t.reshape(-1)[:n],
        hit.reshape(-1)[:n],
        kind.reshape(-1)[:n],
        index.reshape(-1)[:n],
        normal.reshape(-1, 3)[:n],
    )
