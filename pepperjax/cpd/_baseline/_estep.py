"""E-step of Coherent Point Drift, blocked over target points (never the N x M matrix).

For the GMM with centroids ``TY`` (M, 3), isotropic variance ``sigma2`` and a uniform outlier
component of weight ``w`` (Myronenko & Song 2010, eq. 6-7), the posterior of centroid m given
target point n is

    P[m, n] = exp(-|x_n - TY_m|^2 / (2 sigma2)) / (sum_k exp(-|x_n - TY_k|^2 / (2 sigma2)) + c),
    c = (2 pi sigma2)^(D/2) w / (1 - w) M / N,

with N, M the *valid* counts. The M-step needs only ``P1 = P 1`` (M,), ``Pt1 = P^T 1`` (N,),
``PX = P X`` (M, 3) and the negative log-likelihood

    L = -sum_n log(sum_m exp(-|x_n - TY_m|^2 / (2 sigma2)) + c) + D N / 2 log(sigma2)

(the quantity of the reference implementation's ``cpd_P``). They are accumulated over blocks of
target points inside ``lax.scan``; one block holds a (block, M) slice of the kernel. The
exponent uses the matmul form ``-(|x|^2 + |y|^2 - 2 x.y) / (2 sigma2)`` and a per-column max shift
(a log-sum-exp), so a target point far from every centroid never divides 0 by 0.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

__all__ = ["EStats", "auto_block_size", "estep_dense"]

# Masked centroids get this added to their exponent: exp() of it is exactly 0 in float32/64.
_MASK_BIAS = -1e4


class EStats(NamedTuple):
    """Sufficient statistics of one E-step."""

    P1: Float[Array, " M"]
    Pt1: Float[Array, " N"]
    PX: Float[Array, "M 3"]
    nll: Float[Array, ""]


def auto_block_size(n: int, m: int) -> int:
    """Target points per E-step block: 256 for up to 4096 model points, else 512.

    Measured on this 2-core machine (rigid, 30 iterations, fused E-step): at 100 x 100 (8670
    points each) blocks of 256 / 512 / 1024 took 1.30 / 1.23 / 1.25 s; at 50 x 50 (2150 points)
    256 / 1024 / 2048 took 0.093 / 0.137 / 0.163 s. Larger blocks amortize the scan's per-step
    cost until the (block, M) slice falls out of cache. Never more than the (rounded-up) number
    of target points.
    """
    block = 256 if m <= 4096 else 512
    return int(min(block, max(8, 1 << (max(n, 1) - 1).bit_length())))


def estep_dense(
    X: Float[Array, "N 3"],
    x_mask: Bool[Array, " N"],
    TY: Float[Array, "M 3"],
    y_mask: Bool[Array, " M"],
    sigma2: Float[Array, ""],
    log_c: Float[Array, ""],
    *,
    block_size: int,
) -> EStats:
    """Exact E-step, blocked over target points.

    Parameters
    ----------
    X, x_mask : target points and validity mask.
    TY, y_mask : transformed model points (GMM centroids) and validity mask.
    sigma2 : GMM variance (same units as X squared).
    log_c : log of the outlier constant ``c`` (``-inf`` for ``w = 0``).
    block_size : target points per block (static).
    """
    n, d = X.shape
    nb = -(-n // block_size)
    pad = nb * block_size - n
    Xp = jnp.pad(X, ((0, pad), (0, 0)))
    mp = jnp.pad(x_mask, (0, pad))
    inv2s = 0.5 / sigma2
    # Shift by the row max unless the outlier constant bounds the denominator: with c > e^-60,
    # a row whose kernels all underflow (< e^-87 in float32) has P < e^-27, i.e. zero anyway.
    shift = ~(log_c > -60.0)
    # logk[m, n] = ya[m] . [x_n, 1] - |x_n|^2 / (2 sigma2)
    ya = jnp.concatenate(
        [TY * (2.0 * inv2s), (-inv2s * jnp.sum(TY * TY, axis=1)
                              + jnp.where(y_mask, 0.0, _MASK_BIAS))[:, None]],
        axis=1,
    )

    def body(carry, blk):
        P1, PX, nll = carry
        xb, mb = blk
        xa = jnp.concatenate([xb, jnp.ones_like(xb[:, :1])], axis=1)
        # (block, M) layout: the reductions run over the contiguous model axis.
        # the four outer products as elementwise work: XLA fuses them with the exp below
        logk = (
            xa[:, 0:1] * ya[None, :, 0]
            + xa[:, 1:2] * ya[None, :, 1]
            + xa[:, 2:3] * ya[None, :, 2]
            + (ya[None, :, 3] - inv2s * jnp.sum(xb * xb, axis=1)[:, None])
        )
        # With an outlier term (c > 0) no shift is needed: a row whose kernels all underflow
        # gets P = 0 where the exact value is below float precision anyway. Without it (w = 0)
        # the per-row max shift keeps 0/0 away. Skipping the max saves one pass over the block.
        mx = jax.lax.cond(
            shift, lambda: jnp.max(logk, axis=1), lambda: jnp.zeros(logk.shape[:1], logk.dtype)
        )
        e = jnp.exp(logk - mx[:, None])
        ssum = jnp.sum(e, axis=1)
        logden = jnp.logaddexp(mx + jnp.log(ssum), log_c)
        wcol = jnp.where(mb, jnp.exp(mx - logden), 0.0)
        pt1 = ssum * wcol
        lhs = jnp.concatenate([wcol[:, None], xb * wcol[:, None]], axis=1)
        acc = lhs.T @ e  # (4, M)
        nll = nll - jnp.sum(jnp.where(mb, logden, 0.0))
        return (P1 + acc[0], PX + acc[1:].T, nll), pt1

    m = TY.shape[0]
    init = (jnp.zeros((m,), X.dtype), jnp.zeros((m, d), X.dtype), jnp.zeros((), X.dtype))
    blocks = (Xp.reshape(nb, block_size, d), mp.reshape(nb, block_size))
    if nb == 1:  # one block: no loop (faster to compile)
        (P1, PX, nll), pt1 = body(init, (blocks[0][0], blocks[1][0]))
    else:
        (P1, PX, nll), pt1 = jax.lax.scan(body, init, blocks)
    n_valid = jnp.sum(x_mask).astype(X.dtype)
    nll = nll + 0.5 * d * n_valid * jnp.log(sigma2)
    return EStats(P1=P1, Pt1=pt1.reshape(-1)[:n], PX=PX, nll=nll)
