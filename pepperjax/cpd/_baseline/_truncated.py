"""Truncated E-step: skip tile pairs whose every kernel entry is below exp(-cutoff).

Points are put in Morton (Z-curve) order once, before the EM loop (the model in its own frame:
``TY`` is an affine image of ``Y``, so a compact tile of ``Y`` stays compact). Each tile gets a
bounding sphere; for a block of target points only the ``k_tiles`` model tiles nearest by sphere
distance are evaluated (the same log-sum-exp kernel as :func:`estep_dense` on the gathered tiles),
and their sums are scattered back. A pair is dropped only if its lower-bound distance gives
``|x - y|^2 / (2 sigma2) > cutoff``: each target point then loses at most ``M exp(-cutoff)``
of kernel mass. If some block needs more than ``k_tiles`` tiles (large sigma, early
iterations), the caller falls back to the dense E-step for that iteration.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

from ._estep import _MASK_BIAS, EStats, estep_dense

__all__ = ["estep_truncated", "morton_order", "tile_spheres", "tiles_needed"]


def morton_order(P: Float[Array, "N 3"], mask: Bool[Array, " N"]) -> Int[Array, " N"]:
    """Permutation putting valid points in Z-curve order (10 bits per axis), masked ones last."""
    lo = jnp.min(jnp.where(mask[:, None], P, jnp.inf), axis=0)
    hi = jnp.max(jnp.where(mask[:, None], P, -jnp.inf), axis=0)
    q = jnp.clip((P - lo) / jnp.maximum(hi - lo, 1e-12) * 1023.0, 0, 1023).astype(jnp.uint32)

    def spread(v):  # 10 bits -> every third bit of 30
        v = (v | (v << 16)) & 0x030000FF
        v = (v | (v << 8)) & 0x0300F00F
        v = (v | (v << 4)) & 0x030C30C3
        v = (v | (v << 2)) & 0x09249249
        return v

    code = spread(q[:, 0]) | (spread(q[:, 1]) << 1) | (spread(q[:, 2]) << 2)
    code = jnp.where(mask, code, jnp.uint32(0xFFFFFFFF))
    return jnp.argsort(code, stable=True)


def tile_spheres(
    P: Float[Array, "T B 3"], mask: Bool[Array, "T B"]
) -> tuple[Float[Array, "T 3"], Float[Array, " T"], Bool[Array, " T"]]:
    """Centre, radius and non-emptiness of each tile's valid points."""
    cnt = jnp.sum(mask, axis=1)
    c = jnp.sum(jnp.where(mask[..., None], P, 0.0), axis=1) / jnp.maximum(cnt, 1)[:, None]
    r = jnp.sqrt(jnp.max(jnp.where(mask, jnp.sum((P - c[:, None]) ** 2, -1), 0.0), axis=1))
    return c, r, cnt > 0


def tiles_needed(cx, rx, ex, cy, ry, ey, cut2):
    """Lower-bound squared tile-sphere distances (nbx, nby) (inf for empty tiles) and, per
    target tile, the number of model tiles within the cutoff."""
    d = jnp.sqrt(jnp.sum((cx[:, None] - cy[None]) ** 2, -1)) - rx[:, None] - ry[None]
    d2 = jnp.maximum(d, 0.0) ** 2
    d2 = jnp.where(ex[:, None] & ey[None], d2, jnp.inf)
    return d2, jnp.sum(d2 < cut2, axis=1)


def estep_truncated(
    X: Float[Array, "N 3"],
    x_mask: Bool[Array, " N"],
    TY: Float[Array, "M 3"],
    y_mask: Bool[Array, " M"],
    sigma2: Float[Array, ""],
    log_c: Float[Array, ""],
    d2: Float[Array, "nbx nby"],
    counts: Int[Array, " nbx"],
    *,
    block_n: int,
    block_m: int,
    k_tiles: int,
    n_overflow: int,
) -> EStats:
    """E-step over the ``k_tiles`` nearest model tiles of each target block (N, M multiples of
    the block sizes; points in Morton order). Up to ``n_overflow`` target blocks that need more
    tiles (a Z-curve jump makes a wide tile) are done densely; the caller checks that there are
    no more than that."""
    n, d = X.shape
    m = TY.shape[0]
    nbx, nby = n // block_n, m // block_m
    inv2s = 0.5 / sigma2
    ya = jnp.concatenate(
        [TY * (2.0 * inv2s), (-inv2s * jnp.sum(TY * TY, axis=1)
                              + jnp.where(y_mask, 0.0, _MASK_BIAS))[:, None]], axis=1,
    ).reshape(nby, block_m, d + 1)
    _, idx = jax.lax.top_k(-d2, k_tiles)  # (nbx, K) nearest tiles first

    def body(carry, blk):
        P1, PX, nll = carry
        xb, mb, ib = blk
        yab = ya[ib].reshape(k_tiles * block_m, d + 1)
        xa = jnp.concatenate([xb, jnp.ones_like(xb[:, :1])], axis=1)
        logk = xa @ yab.T - inv2s * jnp.sum(xb * xb, axis=1)[:, None]
        mx = jnp.max(logk, axis=1)
        e = jnp.exp(logk - mx[:, None])
        ssum = jnp.sum(e, axis=1)
        logden = jnp.logaddexp(mx + jnp.log(ssum), log_c)
        wcol = jnp.where(mb, jnp.exp(mx - logden), 0.0)
        lhs = jnp.concatenate([wcol[:, None], xb * wcol[:, None]], axis=1)
        acc = (lhs.T @ e).reshape(d + 1, k_tiles, block_m)
        P1 = P1.at[ib].add(acc[0])
        PX = PX.at[ib].add(jnp.moveaxis(acc[1:], 0, -1))
        nll = nll - jnp.sum(jnp.where(mb, logden, 0.0))
        return (P1, PX, nll), ssum * wcol

    init = (jnp.zeros((nby, block_m), X.dtype), jnp.zeros((nby, block_m, d), X.dtype),
            jnp.zeros((), X.dtype))
    over = counts > k_tiles
    Xb = X.reshape(nbx, block_n, d)
    mask_b = x_mask.reshape(nbx, block_n)
    blocks = (Xb, mask_b & ~over[:, None], idx)
    (P1, PX, nll), pt1 = jax.lax.scan(body, init, blocks)
    n_valid = jnp.sum(mask_b & ~over[:, None]).astype(X.dtype)
    nll = nll + 0.5 * d * n_valid * jnp.log(sigma2)
    P1, PX = P1.reshape(m), PX.reshape(m, d)
    if n_overflow > 0:
        _, ov = jax.lax.top_k(counts, n_overflow)
        mo = mask_b[ov] & over[ov][:, None]
        dense = estep_dense(Xb[ov].reshape(-1, d), mo.reshape(-1), TY, y_mask, sigma2, log_c,
                            block_size=block_n * n_overflow)
        P1, PX, nll = P1 + dense.P1, PX + dense.PX, nll + dense.nll
        pt1 = pt1.at[ov].add(dense.Pt1.reshape(n_overflow, block_n))
    return EStats(P1=P1, Pt1=pt1.reshape(n), PX=PX, nll=nll)
