r"""A tapered superellipsoid fruit model in frame F (axis +z, tip at 0, stem end at ``length``).

The peers fit superellipsoids to the points of a sweet pepper (Lehnert et al. 2016); this is the
same family with a linear taper along the axis, so the stem end can be wider than the tip as on
a real fruit, and with two squareness exponents, so its top can be flat and its cross-section
square-ish. Against the thesis's half cone (§3.3.2), whose "wrong model choice" §3.3.3 names as
a cause of the Z error ("more like a segment"), the shape can follow the fruit instead of the
fit "changing the distance".

Implicit function (frame F, mm). With the centre ``o = (0, 0, h)``, ``h = length / 2``,
``p = q - o`` and ``u = p_z / h``::

    f(u) = 1 + taper u                              (cross-section scale, 1 -/+ taper at tip/top)
    X = p_x / (a f),  Y = p_y / (b f)
    F(q) = (|X|^(2/e2) + |Y|^(2/e2))^(e2/e1) + |u|^(2/e1)          surface: F = 1

``e1`` shapes the profile along the axis (1: elliptic, < 1: flatter top and tip), ``e2`` the
cross-section (1: elliptic, < 1: square-ish). The tip is ``(0, 0, 0)`` and the stem end's centre
``(0, 0, length)``: :attr:`Superellipsoid.top_centre`, as for every model of frame F.

Distance (the bound used by the fit and by the tests). Along the ray from ``o`` through ``q``
(unit direction ``v``, ``r = |p|``) the surface lies at radius ``rho(v)`` (``F(o + rho v) = 1``,
a few Newton steps; closed form without taper). Let ``n`` be the outward unit normal there.

* radial distance ``d_rad = |r - rho|``: the distance to one surface point, so an upper bound of
  the Euclidean distance ``d_E`` everywhere;
* tangent-plane distance ``d_tan = (r - rho) (v . n)``: signed (positive outside), smooth,
  first-order exact. For a convex body (``e1, e2 <= 2``, ``|taper| < 1`` as tested) the tangent
  plane supports the body, so ``|d_tan| <= d_E <= d_rad`` outside and ``d_E <= |d_tan| <= d_rad``
  inside; ``d_tan = d_rad = d_E = 0`` on the surface.

:meth:`Superellipsoid.surface_distance` is ``|d_tan|`` measured to the visible half (``x <= 0``; a
point behind, ``x > 0``, is measured to the rim plane as the half ellipsoid does);
:meth:`Superellipsoid.signed_distance` is ``d_tan`` of the closed surface, the fit's residual.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float

from .._errors import InputError
from ..models import _as_points, _check_count, _check_positive, _float, _nan_unless_finite

__all__ = ["Superellipsoid"]

_NEWTON_STEPS = 8
_TINY = 1e-12


def _check_range(field: str, value, lo: float, hi: float) -> None:
    if isinstance(value, jax.core.Tracer):
        return
    arr = np.asarray(value)
    if arr.shape != () or not np.isfinite(arr) or not lo < float(arr) < hi:
        raise InputError(field, value, f"must be a finite scalar in ({lo}, {hi})")


def _spow(x: Array, p: Array) -> Array:
    """``|x|^p`` with a finite gradient at ``x = 0`` (``p > 1``) and ``0`` there."""
    ax = jnp.abs(x)
    pos = ax > _TINY
    return jnp.where(pos, jnp.exp(p * jnp.log(jnp.where(pos, ax, 1.0))), 0.0)


class Superellipsoid(eqx.Module):
    """A tapered superellipsoid of revolution-like shape, frame F (module docstring).

    Parameters
    ----------
    a : float
        Semi-axis across the fruit in depth (``x``, away from the sensor) at mid-length, mm.
    b : float
        Semi-axis across the fruit laterally (``y``) at mid-length, mm.
    length : float
        Tip to stem end along the axis, mm.
    e1, e2 : float
        Squareness exponents along the axis and of the cross-section, in ``(0.1, 2)``.
    taper : float
        Linear taper in ``(-0.9, 0.9)``: the cross-section scale runs from ``1 - taper`` at the
        tip to ``1 + taper`` at the stem end.

    Examples
    --------
    >>> m = Superellipsoid()
    >>> pts, mask = m.grid(30)
    >>> pts.shape, bool(mask.any())
    ((900, 3), True)
    >>> float(m.surface_distance(pts[mask]).max()) < 1e-2
    True
    """

    a: Float[Array, ""]
    b: Float[Array, ""]
    length: Float[Array, ""]
    e1: Float[Array, ""]
    e2: Float[Array, ""]
    taper: Float[Array, ""]

    def __init__(self, a=19.0, b=20.0, length=86.0, e1=0.6, e2=1.0, taper=0.3):
        for name, v in (("a", a), ("b", b), ("length", length)):
            _check_positive(name, v)
        _check_range("e1", e1, 0.1, 2.0)
        _check_range("e2", e2, 0.1, 2.0)
        _check_range("taper", taper, -0.9, 0.9)
        self.a, self.b, self.length = _float(a), _float(b), _float(length)
        self.e1, self.e2, self.taper = _float(e1), _float(e2), _float(taper)

    # -- frame F ---------------------------------------------------------------------------
    @property
    def top_centre(self) -> Float[Array, " 3"]:
        """``(0, 0, length)``: centre of the stem end."""
        zero = jnp.zeros_like(self.length)
        return jnp.stack([zero, zero, self.length])

    @property
    def axis(self) -> Float[Array, " 3"]:
        """``(0, 0, 1)``: unit axis from the tip to the stem end."""
        return jnp.array([0.0, 0.0, 1.0], dtype=self.length.dtype)

    # -- implicit function -----------------------------------------------------------------
    def implicit(self, q: Float[Array, " 3"]) -> Float[Array, ""]:
        """``F(q)`` of the module docstring at one point of F (1 on the surface, < 1 inside)."""
        h = 0.5 * self.length
        u = (q[2] - h) / h
        f = jnp.maximum(1.0 + self.taper * u, 1e-3)
        X, Y = q[0] / (self.a * f), q[1] / (self.b * f)
        s = _spow(X, 2.0 / self.e2) + _spow(Y, 2.0 / self.e2)
        return _spow(s, self.e2 / self.e1) + _spow(u, 2.0 / self.e1)

    def _ray(self, q: Array) -> tuple[Array, Array, Array, Array]:
        """``(r, rho, v, n)``: radius of ``q`` and of the surface along the ray from the centre,
        the ray's unit direction and the outward unit normal at the surface point."""
        o = jnp.stack([0.0 * self.length, 0.0 * self.length, 0.5 * self.length])
        p = q - o
        r = jnp.sqrt(jnp.sum(p * p) + _TINY)
        v = p / r

        # F(o + rho v) = rho^(2/e1) G(rho), G = A f^(-2/e1) + C, f = 1 + taper w rho: the
        # surface radius solves psi(rho) = rho G^(e1/2) - 1 = 0 (closed form without taper)
        vx, vy = v[0] / self.a, v[1] / self.b
        A = _spow(_spow(vx, 2.0 / self.e2) + _spow(vy, 2.0 / self.e2), self.e2 / self.e1)
        C = _spow(v[2] / (0.5 * self.length), 2.0 / self.e1)
        kw = self.taper * v[2] / (0.5 * self.length)

        def psi(rho, A, C, kw, e1):
            f = jnp.maximum(1.0 + kw * rho, 1e-3)
            g = A * f ** (-2.0 / e1) + C
            val = rho * g ** (0.5 * e1) - 1.0
            slope = g ** (0.5 * e1) - rho * g ** (0.5 * e1 - 1.0) * A * f ** (-2.0 / e1 - 1) * kw
            return val, jnp.maximum(slope, _TINY)

        # Newton steps on constants (no derivatives), then one step with derivatives: at the
        # root its derivative is the implicit-function one, -dpsi / psi'(rho)
        consts = jax.lax.stop_gradient((A, C, kw, self.e1))
        rho0 = 1.0 / (consts[0] + consts[1]) ** (0.5 * consts[3])  # exact if taper = 0

        def step(_, rho):
            val, slope = psi(rho, *consts)
            return jnp.maximum(rho - val / slope, 1e-3)

        rho_c = jax.lax.fori_loop(0, _NEWTON_STEPS, step, rho0, unroll=True)
        slope = psi(rho_c, *consts)[1]
        rho = rho_c - psi(rho_c, A, C, kw, self.e1)[0] / slope
        g = jax.grad(self.implicit)(o + rho * v)
        n = g / jnp.sqrt(jnp.sum(g * g) + _TINY)
        return r, rho, v, n

    def _signed_one(self, q: Array) -> Array:
        r, rho, v, n = self._ray(q)
        return (r - rho) * jnp.dot(v, n)

    def _radial_one(self, q: Array) -> Array:
        r, rho, _, _ = self._ray(q)
        return jnp.abs(r - rho)

    def _visible_one(self, q: Array) -> Array:
        # hidden side (x > 0): measure from the rim plane x = 0 (exact on the visible side by
        # the model's mirror symmetry x -> -x)
        x = q[0]
        q0 = q.at[0].set(jnp.minimum(x, 0.0))
        d = jnp.abs(self._signed_one(q0))
        return jnp.sqrt(jnp.maximum(x, 0.0) ** 2 + d * d)

    # -- public distances ------------------------------------------------------------------
    def signed_distance(self, points: Float[ArrayLike, "N 3"]) -> Float[Array, " N"]:
        """Signed tangent-plane distance ``d_tan`` to the closed surface (mm, > 0 outside).

        First-order exact; for the convex shapes of the tested range ``|d_tan| <= d_E`` outside
        and ``d_E <= |d_tan|`` inside, and ``|d_tan| <= d_rad`` (:meth:`radial_distance`).
        """
        pts = _as_points(points)
        return _nan_unless_finite(_signed(self, pts), pts)

    def radial_distance(self, points: Float[ArrayLike, "N 3"]) -> Float[Array, " N"]:
        """Distance along the ray from the centre to the closed surface: an upper bound of the
        Euclidean distance (mm)."""
        pts = _as_points(points)
        return _nan_unless_finite(_radial(self, pts), pts)

    def surface_distance(self, points: Float[ArrayLike, "N 3"]) -> Float[Array, " N"]:
        """Distance of each point to the visible half (``x <= 0``) of the surface, mm.

        ``|d_tan|`` for points on the visible side; points behind (``x > 0``) are measured to the
        rim plane: ``sqrt(x^2 + d_tan(0, y, z)^2)``. Jit-able and differentiable.
        """
        pts = _as_points(points)
        return _nan_unless_finite(_visible(self, pts), pts)

    # -- sampling --------------------------------------------------------------------------
    def half_width_at(self, z: Float[ArrayLike, "*shape"]) -> Float[Array, "*shape"]:
        """Lateral half-width ``|y|`` of the cross-section at height ``z`` (0 outside [0, L])."""
        z = jnp.asarray(z, dtype=self.length.dtype)
        h = 0.5 * self.length
        u = jnp.clip((z - h) / h, -1.0, 1.0)
        f = jnp.maximum(1.0 + self.taper * u, 1e-3)
        w = jnp.maximum(1.0 - _spow(u, 2.0 / self.e1), 0.0)
        return self.b * f * _spow(w, 0.5 * self.e1)

    def grid(self, n: int) -> tuple[Float[Array, "N 3"], Bool[Array, " N"]]:
        """Height field ``x(y, z) <= 0`` of the visible half on an ``n x n`` lattice.

        Same layout as :meth:`pepperjax.models.TruncatedCone.grid`: ``z in [0, length]``,
        ``y`` over the widest cross-section, row ``i * n + j`` = node ``(z_i, y_j)``; nodes off
        the surface are masked and hold the rim point at the same height (finite).
        """
        return _grid(self, _check_count("n", n))

    def _grid(self, n: int) -> tuple[Array, Array]:
        dt = self.length.dtype
        s = jnp.linspace(0.0, 1.0, n, dtype=dt)
        zs = s * self.length
        bz = self.half_width_at(zs)
        y_max = jnp.max(bz)
        zz, yy = jnp.meshgrid(zs, (2.0 * s - 1.0) * y_max, indexing="ij")
        h = 0.5 * self.length
        u = (zz - h) / h
        f = jnp.maximum(1.0 + self.taper * u, 1e-3)
        bzz = bz[:, None] * jnp.ones_like(yy)
        valid = (jnp.abs(yy) <= bzz) & (bzz > 0)
        y_c = jnp.clip(yy, -bzz, bzz)
        w = jnp.maximum(1.0 - _spow(u, 2.0 / self.e1), 0.0)
        rest = jnp.maximum(_spow(w, self.e1 / self.e2) - _spow(y_c / (self.b * f), 2.0 / self.e2),
                           0.0)
        x = -self.a * f * _spow(rest, 0.5 * self.e2)
        points = jnp.stack([x, y_c, zz], axis=-1).reshape(n * n, 3)
        return points, valid.reshape(n * n)

    def surface_samples(self, n_u: int, n_phi: int) -> Float[Array, "N 3"]:
        """Points on the closed surface by rays from the centre over (polar angle, azimuth): a
        dense set for brute-force checks of the distances."""
        n_u, n_phi = _check_count("n_u", n_u), _check_count("n_phi", n_phi)
        dt = self.length.dtype
        th = jnp.linspace(0.0, jnp.pi, n_u, dtype=dt)
        ph = jnp.linspace(0.0, 2 * jnp.pi, n_phi, endpoint=False, dtype=dt)
        tt, pp = jnp.meshgrid(th, ph, indexing="ij")
        v = jnp.stack([jnp.sin(tt) * jnp.cos(pp), jnp.sin(tt) * jnp.sin(pp), jnp.cos(tt)], -1)
        v = v.reshape(-1, 3)
        o = jnp.array([0.0, 0.0, 1.0], dt) * 0.5 * self.length
        # a point far inside along v, then its ray's surface radius
        _, rho, _, _ = jax.vmap(lambda d: self._ray(o + 1e-2 * d))(v)
        return o + rho[:, None] * v


_grid = eqx.filter_jit(lambda m, n: m._grid(n))
_signed = eqx.filter_jit(lambda m, p: jax.vmap(m._signed_one)(p))
_radial = eqx.filter_jit(lambda m, p: jax.vmap(m._radial_one)(p))
_visible = eqx.filter_jit(lambda m, p: jax.vmap(m._visible_one)(p))
