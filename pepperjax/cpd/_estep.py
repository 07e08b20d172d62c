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
from jaxtyping import Array, Bool, Float, Int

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
    """Target points per E-step block: 128, never more than the (rounded-up) number N.

    Measured on this 2-core machine with the structure-of-arrays E-step (30 E-steps alone,
    w = 0, interleaved rounds, CPU s, machine load 9-16): 50 x 50 (2304 model points), block
    64 / 128 / 256 / 512 = 0.28 / 0.27 / 0.23 / 0.26 (within the noise of each other); 100 x 100
    (8960), 128 / 512 = 3.4 / 4.8 and 3.9 / 5.5 in two runs (a (128, M) slice of 4.6 MB stays
    nearer the cache than 18 MB). The earlier (M, 4) layout had favoured 512 at 100 x 100 on a
    quiet machine. ``block_size`` overrides the rule (larger on a GPU).
    """
    del m  # the rule no longer depends on the model size
    return int(min(128, max(8, 1 << (max(n, 1) - 1).bit_length())))


def estep_dense(
    X: Float[Array, "N 3"],
    x_mask: Bool[Array, " N"],
    TY: Float[Array, "M 3"],
    y_mask: Bool[Array, " M"],
    sigma2: Float[Array, ""],
    log_c: Float[Array, ""],
    *,
    block_size: int,
    n_blocks: Int[Array, ""] | None = None,
) -> EStats:
    """Exact E-step, blocked over target points.

    Parameters
    ----------
    X, x_mask : target points and validity mask.
    TY, y_mask : transformed model points (GMM centroids) and validity mask.
    sigma2 : GMM variance (same units as X squared).
    log_c : log of the outlier constant ``c`` (``-inf`` for ``w = 0``).
    block_size : target points per block (static).
    n_blocks : int scalar, optional (may be traced)
        Only the first ``n_blocks`` blocks are evaluated: the caller promises that every later
        block is all masked. A masked row adds exactly zero to every sum, so the statistics are
        the same; one compiled program then serves every valid count of a padded shape. The
        loop bound is dynamic, so reverse-mode differentiation needs ``None`` (a static scan
        over all blocks).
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
    # logk[n, m] = x_n . ya[:, m] + yc[m] + xc[n], the exponent -|x_n - TY_m|^2 / (2 sigma2)
    # (eq. 7) in matmul form. Structure of arrays: the model's three coordinates and its
    # constant term as contiguous (M,) rows, so the fused exp loop reads four unit-stride
    # vectors (an (M, 4) layout makes it gather with stride 4: ~1.4x slower on CPU).
    ya = (TY * (2.0 * inv2s)).T  # (3, M)
    yc = -inv2s * jnp.sum(TY * TY, axis=1) + jnp.where(y_mask, 0.0, _MASK_BIAS)
    xc = -inv2s * jnp.sum(Xp * Xp, axis=1)  # (N_pad,)

    def body(carry, blk):
        P1, PX, nll = carry
        xb, mb, xcb = blk
        # (block, M) layout: the reductions run over the contiguous model axis; the three
        # outer products as elementwise work, which XLA fuses with the exp below
        logk = (
            xb[:, 0:1] * ya[0][None, :]
            + xb[:, 1:2] * ya[1][None, :]
            + xb[:, 2:3] * ya[2][None, :]
            + (yc[None, :] + xcb[:, None])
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
        # P1 and PX in one (4, block) x (block, M) product: the block of P is read once
        lhs = jnp.concatenate([wcol[:, None], xb * wcol[:, None]], axis=1)
        acc = lhs.T @ e  # (4, M)
        nll = nll - jnp.sum(jnp.where(mb, logden, 0.0))
        return (P1 + acc[0], PX + acc[1:].T, nll), pt1

    m = TY.shape[0]
    init = (jnp.zeros((m,), X.dtype), jnp.zeros((m, d), X.dtype), jnp.zeros((), X.dtype))
    blocks = (Xp.reshape(nb, block_size, d), mp.reshape(nb, block_size),
              xc.reshape(nb, block_size))
    if nb == 1:  # one block: no loop (faster to compile)
        (P1, PX, nll), pt1 = body(init, jax.tree.map(lambda b: b[0], blocks))
    elif n_blocks is None:
        (P1, PX, nll), pt1 = jax.lax.scan(body, init, blocks)
    else:
        # the scan's loop with a dynamic trip count: the same body on the same block slices
        def loop(i, state):
            carry, out = state
            blk = jax.tree.map(lambda b: jax.lax.dynamic_index_in_dim(b, i, keepdims=False),
                               blocks)
            carry, p = body(carry, blk)
            return carry, jax.lax.dynamic_update_index_in_dim(out, p, i, 0)

        pt1 = jnp.zeros((nb, block_size), X.dtype)
        (P1, PX, nll), pt1 = jax.lax.fori_loop(
            0, jnp.minimum(n_blocks, nb).astype(jnp.int32), loop, (init, pt1))
    n_valid = jnp.sum(x_mask).astype(X.dtype)
    nll = nll + 0.5 * d * n_valid * jnp.log(sigma2)
    return EStats(P1=P1, Pt1=pt1.reshape(-1)[:n], PX=PX, nll=nll)
