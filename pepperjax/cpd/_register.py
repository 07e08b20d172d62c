"""Coherent Point Drift driver: validation, normalization, the EM loop, batching."""

from __future__ import annotations

import math
import numbers
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from .._errors import InputError
from ..geometry import Transform as Fit
from ._estep import auto_block_size, estep_dense
from ._methods import METHODS, MStep, MStepParams, moments
from ._result import CPDResult, SolverCode
from ._truncated import estep_truncated, morton_order, tile_spheres, tiles_needed

__all__ = ["register", "register_batch"]

# Floor of sigma2 in normalized units (the reference clamps sigma2 <= 0 to a small positive value).
SIGMA2_MIN = 1e-7
# Truncated E-step: drop pairs with |x - y|^2 / (2 sigma2) > _CUTOFF (exp(-16) = 1.1e-7).
_CUTOFF = 16.0
_TILE = 64  # points per tile of the truncated E-step
_TILE_FRACTION = 0.3  # model tiles evaluated per target tile (else: dense for that iteration)
_OVERFLOW_FRACTION = 0.05  # target tiles allowed to exceed that (done densely)
_TRUNC_MIN_TILES = 24  # below this many model tiles the dense E-step is used
# A covariance eigenvalue below this fraction of the largest counts as a missing dimension.
_RANK_RTOL = 1e-5


def _resolve_method(method: Any) -> MStep:
    if isinstance(method, MStep):
        return method
    if isinstance(method, type) and issubclass(method, MStep):
        return method()
    if isinstance(method, str) and method in METHODS:
        return METHODS[method]()
    raise InputError("method", method, f"expected one of {sorted(METHODS)} or an MStep instance")


def _is_concrete(x: Any) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _check_points(name: str, P: Any, batched: bool) -> Array:
    if not hasattr(P, "shape") and not isinstance(P, (list, tuple)):
        raise InputError(name, P, "expected an array of points")
    P = jnp.asarray(P)
    nd = 3 if batched else 2
    if P.ndim != nd or P.shape[-1] != 3:
        want = "(B, N, 3)" if batched else "(N, 3)"
        raise InputError(name, P, f"expected shape {want}, got {tuple(P.shape)}")
    if P.shape[-2] == 0:
        raise InputError(name, P, "empty point set")
    if not (jnp.issubdtype(P.dtype, jnp.floating) or jnp.issubdtype(P.dtype, jnp.integer)):
        raise InputError(name, P, f"expected a real dtype, got {P.dtype}")
    return P


def _check_mask(name: str, mask: Any, shape: tuple[int, ...]) -> Array:
    if mask is None:
        return jnp.ones(shape, dtype=bool)
    mask = jnp.asarray(mask)
    if mask.shape != shape:
        raise InputError(name, mask, f"expected shape {shape} (one flag per point)")
    if mask.dtype != bool:
        if not jnp.issubdtype(mask.dtype, jnp.integer):
            raise InputError(name, mask, f"expected a bool mask, got dtype {mask.dtype}")
        mask = mask != 0
    return mask


def _check_scalar(name: str, value: Any, lo: float, hi: float, lo_open: bool, hi_open: bool):
    if value is None or not _is_concrete(value):
        return
    try:
        v = float(np.asarray(value))
    except (TypeError, ValueError) as err:
        raise InputError(name, value, "expected a real number") from err
    ok_lo = v > lo if lo_open else v >= lo
    ok_hi = v < hi if hi_open else v <= hi
    if not (ok_lo and ok_hi and not math.isnan(v)):
        lb = "(" if lo_open else "["
        hb = ")" if hi_open else "]"
        raise InputError(name, value, f"expected a value in {lb}{lo}, {hi}{hb}")


class _Options(NamedTuple):
    mstep: MStep
    max_iter: int | None  # static only for the scan path (traced in the while path)
    block_size: int | None
    normalize: bool
    differentiable: bool
    has_sigma2: bool
    estep: str


def _validate(X, Y, method, w, max_iter, tol, sigma2, x_mask, y_mask, block_size, normalize,
              differentiable, batched, estep="dense"):
    if estep not in ("auto", "dense", "truncated"):
        raise InputError("estep", estep, "expected 'auto', 'dense' or 'truncated'")
    X = _check_points("X", X, batched)
    Y = _check_points("Y", Y, batched)
    if batched and X.shape[0] != Y.shape[0]:
        raise InputError("Ys", Y, f"batch size {Y.shape[0]} != batch size of Xs {X.shape[0]}")
    dtype = jnp.promote_types(X.dtype, Y.dtype)
    if not jnp.issubdtype(dtype, jnp.floating):
        dtype = jnp.float32
    X = X.astype(dtype)
    Y = Y.astype(dtype)
    x_mask = _check_mask("x_mask", x_mask, X.shape[:-1])
    y_mask = _check_mask("y_mask", y_mask, Y.shape[:-1])
    mstep = _resolve_method(method)
    _check_scalar("w", w, 0.0, 1.0, False, True)
    if isinstance(max_iter, bool) or not isinstance(max_iter, numbers.Integral) or max_iter < 0:
        raise InputError("max_iter", max_iter, "expected a non-negative int")
    _check_scalar("tol", tol, -math.inf, math.inf, True, True)  # finite
    _check_scalar("sigma2", sigma2, 0.0, math.inf, True, True)
    if block_size is not None and (
        isinstance(block_size, bool) or not isinstance(block_size, numbers.Integral)
        or block_size < 1
    ):
        raise InputError("block_size", block_size, "expected a positive int or None")
    if differentiable is None:
        differentiable = _is_concrete(tol) and float(np.asarray(tol)) <= 0.0
    max_iter_static = int(max_iter) if differentiable else None
    opts = _Options(mstep=mstep, max_iter=max_iter_static, block_size=block_size,
                    normalize=bool(normalize), differentiable=bool(differentiable),
                    has_sigma2=sigma2 is not None, estep=estep)
    w = jnp.asarray(w, dtype)
    tol = jnp.asarray(tol, dtype)
    sigma2 = jnp.asarray(1.0 if sigma2 is None else sigma2, dtype)
    tol = (tol, jnp.asarray(max_iter, jnp.int32))
    return X, Y, x_mask, y_mask, w, tol, sigma2, opts


def register(
    X: ArrayLike,
    Y: ArrayLike,
    method: str | MStep = "rigid",
    *,
    w: float | ArrayLike = 0.0,
    max_iter: int = 30,
    tol: float | ArrayLike = 1e-5,
    sigma2: float | ArrayLike | None = None,
    x_mask: ArrayLike | None = None,
    y_mask: ArrayLike | None = None,
    block_size: int | None = None,
    normalize: bool = True,
    differentiable: bool | None = None,
    estep: str = "dense",
) -> CPDResult:
    """Register model ``Y`` onto target ``X`` with Coherent Point Drift (rigid or affine).

    Myronenko & Song 2010 (the thesis's model matching, §3.3.2; its result feeds eq. 3-22..3-24).
    EM on a GMM with centroids at the transformed model points plus a uniform outlier component
    of weight ``w``. Convention: ``X ~ s R Y + t`` (rigid, with scale) or ``X ~ Y B^T + t``
    (affine), all in the caller's units (mm) and in the frame of ``X``.

    Parameters
    ----------
    X : (N, 3) array
        Target points (fixed), mm.
    Y : (M, 3) array
        Model points (moving), mm.
    method : "rigid", "affine" or an :class:`MStep` instance
        The M-step strategy.
    w : float in [0, 1)
        Outlier weight; the uniform constant is ``c = (2 pi sigma2)^(3/2) w/(1-w) M/N`` with the
        valid counts N, M.
    max_iter : int
        Maximum number of EM iterations (the thesis uses ``opt.max_it = 30``).
    tol : float
        Stop when the relative change of the negative log-likelihood ``|L - L_old| / |L|`` falls
        to ``tol`` (as the reference ``cpd_rigid``). ``tol <= 0`` runs all ``max_iter``.
    sigma2 : float, optional
        Initial variance in mm^2; default = mean squared distance between all valid pairs.
    x_mask, y_mask : (N,), (M,) bool, optional
        False marks padding: such points get zero weight everywhere (in P, in the counts N, M,
        in sigma2); their coordinates may be anything, even NaN. Concrete (non-traced) masks
        of more than 1024 points are applied before jit, so masked points cost no time:
        masked model points are dropped (count rounded up to 256); valid target points are
        moved first and, in the ``lax.while_loop`` path with the dense E-step, the E-step
        stops after the last of them, so one compiled program serves every valid count of a
        target length (elsewhere masked target points are dropped as the model's).
    block_size : int, optional
        Target points per E-step block (static); default from N, M (a (block, M) kernel slice of
        ~2^20 entries). The N x M matrix is never built.
    normalize : bool
        True (default, as the reference ``cpd_normalize``): each set is shifted to zero mean and
        scaled to unit RMS radius by *its own* centroid and scale; the transform is converted
        back to caller units exactly (``s = s' a_x / a_y``, ``B = B' a_x / a_y``,
        ``t = a_x t' + c_x - B c_y``) and ``sigma2`` is reported in mm^2. False: EM in caller
        units (as pycpd); only a common shift by the mean of the two centroids is applied, which
        leaves every EM iterate unchanged.
    differentiable : bool, optional
        False: ``lax.while_loop`` (forward and ``jacfwd``/``jvp`` work, reverse mode does not).
        True: ``lax.scan`` over ``max_iter`` steps, frozen once converged, so ``jax.grad`` works.
        Default: True when ``tol <= 0`` (all iterations run anyway), else False.
    estep : "auto", "dense" or "truncated"
        "dense": the exact blocked E-step. "truncated": points in Morton order, tiles of 64
        points, only tile pairs whose bounding spheres come closer than
        ``|x - y|^2 / (2 sigma2) = 16`` are evaluated (each dropped kernel entry < 1.1e-7);
        an iteration where some target tile needs more than 30 % of the model tiles (large
        sigma) runs dense. A target point with no model point within the cutoff gets zero
        weight (an outlier) instead of the dense softmax over its far neighbours. Up to 5 % of
        the target tiles may exceed that (a Z-curve jump makes a wide tile); they run dense.
        "auto": "truncated" when the model has >= 24 tiles (M >= ~1500), else "dense".
        Default "dense" (the exact reference). Truncated and dense fits agree to ~1e-5 in
        ``R``, ``s`` and ~1e-3 mm in ``t`` (tests). Gain: ~2x at 50 x 50 grids; none at
        100 x 100 with 2 mm noise, where the cutoff (5.7 sigma ~ 11 mm) still reaches a
        quarter of the surface (see ``experiments/benchmark_cpd.py``).

    Returns
    -------
    CPDResult
        ``R, s, t, B, sigma2, n_iter, converged, status`` (see :class:`SolverCode`), ``.ok``.

    Raises
    ------
    InputError
        At call time for misuse that the shapes and Python values show: not (N, 3), empty, mask
        of the wrong length or dtype, unknown method, ``w`` outside [0, 1), ``sigma2 <= 0``,
        bad ``max_iter``/``block_size``. Value problems visible only under jit do not raise: NaN/inf
        in a valid point gives ``SolverCode.NONFINITE``; all points masked, fewer than 3 (rigid) / 4
        (affine) valid points, collinear sets (or a planar model for affine), or a non-finite
        EM state give ``SolverCode.DEGENERATE``; both return the identity transform, never NaN.

    Notes
    -----
    Accuracy: float32 by default (float64 inputs are kept when ``jax_enable_x64`` is on). Against
    the same code in float64 (30 iterations, a half-cone of ~500 points at ~400 mm, 2 mm noise)
    the float32 fit agrees within 2e-5 in ``R`` and in ``s`` (relative) and 5e-3 mm in ``t``;
    against pycpd (float64) within 2e-5 in ``R``/``s``, 3e-3 mm in ``t`` and 1e-3 (relative) in
    ``sigma2`` (``tests/test_cpd.py``). The matmul form of the exponent loses float32 precision
    as ``|x|^2 / sigma2`` grows (~1e-7 of it): fine at the sigma of a noisy scan (normalized
    sigma2 ~ 5e-3), ~1e-3 relative in ``P`` at normalized sigma2 ~ 2e-4.

    Gradients: the fit is a differentiable function of ``X`` and ``Y`` through the unrolled EM
    iterations; forward mode always, reverse mode with ``differentiable=True``. A shift of the
    target by ``d`` shifts ``t`` by exactly ``d``.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from pepperjax.cpd import register
    >>> Y = jnp.array([[0., 0, 0], [10, 0, 0], [0, 20, 0], [0, 0, 30], [5, 5, 5]])
    >>> res = register(Y + jnp.array([1., 2, 3]), Y, tol=1e-8, max_iter=100)
    >>> bool(res.ok), jnp.round(res.t, 2).tolist()
    (True, [1.0, 2.0, 3.0])
    """
    X, Y, x_mask, y_mask, w, tol, sigma2, opts = _validate(
        X, Y, method, w, max_iter, tol, sigma2, x_mask, y_mask, block_size, normalize,
        differentiable, batched=False, estep=estep)
    # the while loop's dense E-step runs only the blocks up to the last valid target point, so
    # the targets keep their length (valid points first): one program for every valid count
    X, x_mask = _compact(X, x_mask, keep_length=not opts.differentiable and opts.estep == "dense")
    Y, y_mask = _compact(Y, y_mask)
    return _register_jit(X, Y, x_mask, y_mask, w, tol, sigma2, opts)


_BUCKET = 256


def _compact(P, mask, keep_length: bool = False):
    """With a concrete mask, move the valid points first and drop the masked ones before jit
    (the E-step then spends nothing on them); the count is rounded up to a multiple of 256 so
    that few shapes get compiled. ``keep_length``: pad to the full length (rounded up to 256)
    instead, for an E-step that stops after the last valid point: one shape for every count.
    Small sets (<= 1024 points) and sets whose rounded count is not smaller are left as they
    are."""
    if not _is_concrete(mask) or mask.shape[0] <= 4 * _BUCKET:
        return P, mask
    m = np.asarray(mask)
    nv = int(m.sum())
    size = min(m.shape[0], max(_BUCKET, -(-nv // _BUCKET) * _BUCKET))
    if nv == 0 or size >= m.shape[0]:
        return P, mask
    if keep_length:
        size = -(-m.shape[0] // _BUCKET) * _BUCKET
    idx = np.flatnonzero(m)
    idx = np.concatenate([idx, np.full(size - nv, idx[0])])
    return P[idx], jnp.asarray(np.arange(size) < nv)


def register_batch(
    Xs: ArrayLike,
    Ys: ArrayLike,
    x_masks: ArrayLike | None = None,
    y_masks: ArrayLike | None = None,
    method: str | MStep = "rigid",
    *,
    w: float | ArrayLike = 0.0,
    max_iter: int = 30,
    tol: float | ArrayLike = 1e-5,
    sigma2: float | ArrayLike | None = None,
    block_size: int | None = None,
    normalize: bool = True,
    differentiable: bool | None = None,
) -> CPDResult:
    """:func:`register` over a batch of padded pairs ``Xs (B, N, 3)``, ``Ys (B, M, 3)`` (vmap).

    Masks ``(B, N)``, ``(B, M)`` mark the valid points of each pair. ``w``, ``tol``, ``sigma2``
    are shared. Returns a :class:`CPDResult` whose fields carry a leading batch axis; one failed
    pair gets its own status and never affects the others.
    """
    X, Y, x_mask, y_mask, w, tol, sigma2, opts = _validate(
        Xs, Ys, method, w, max_iter, tol, sigma2, x_masks, y_masks, block_size, normalize,
        differentiable, batched=True)
    return _register_batch_jit(X, Y, x_mask, y_mask, w, tol, sigma2, opts)


@eqx.filter_jit
def _register_batch_jit(X, Y, x_mask, y_mask, w, tol, sigma2, opts):
    return jax.vmap(_register_core, in_axes=(0, 0, 0, 0, None, None, None, None))(
        X, Y, x_mask, y_mask, w, tol, sigma2, opts)


@eqx.filter_jit
def _register_jit(X, Y, x_mask, y_mask, w, tol, sigma2, opts):
    return _register_core(X, Y, x_mask, y_mask, w, tol, sigma2, opts)


def _masked_centroid_scale(P, mask, n):
    c = jnp.sum(jnp.where(mask[:, None], P, 0.0), axis=0) / jnp.maximum(n, 1.0)
    r2 = jnp.sum(jnp.where(mask, jnp.sum((P - c) ** 2, axis=1), 0.0)) / jnp.maximum(n, 1.0)
    return c, jnp.sqrt(r2)


def _rank_ok(P, mask, n, min_rank: int):
    Pm = jnp.where(mask[:, None], P, 0.0)
    cov = Pm.T @ Pm / jnp.maximum(n, 1.0)
    ev = jnp.linalg.eigvalsh(cov)  # ascending
    return ev[3 - min_rank] > _RANK_RTOL * jnp.maximum(ev[2], jnp.finfo(P.dtype).tiny)


class _State(NamedTuple):
    it: Int[Array, ""]
    T: MStepParams
    sigma2: Float[Array, ""]
    nll: Float[Array, ""]
    ntol: Float[Array, ""]
    bad: Bool[Array, ""]


def _register_core(
    X: Float[Array, "N 3"],
    Y: Float[Array, "M 3"],
    x_mask: Bool[Array, " N"],
    y_mask: Bool[Array, " M"],
    w: Float[Array, ""],
    tol_max_iter: tuple[Float[Array, ""], Int[Array, ""]],
    sigma2_init: Float[Array, ""],
    opts: _Options,
) -> CPDResult:
    tol, max_iter = tol_max_iter
    dtype = X.dtype
    mstep = opts.mstep
    # --- value checks (under jit: become a status, never an exception) ---
    x_fin = jnp.all(jnp.isfinite(X), axis=1)
    y_fin = jnp.all(jnp.isfinite(Y), axis=1)
    nonfinite = jnp.any(x_mask & ~x_fin) | jnp.any(y_mask & ~y_fin)
    if opts.has_sigma2:
        nonfinite = nonfinite | ~jnp.isfinite(sigma2_init)
    X = jnp.where((x_mask & x_fin)[:, None], X, 0.0)
    Y = jnp.where((y_mask & y_fin)[:, None], Y, 0.0)
    nx = jnp.sum(x_mask).astype(dtype)
    ny = jnp.sum(y_mask).astype(dtype)

    # --- normalization (cpd_normalize) ---
    cx, ax = _masked_centroid_scale(X, x_mask, nx)
    cy, ay = _masked_centroid_scale(Y, y_mask, ny)
    tiny = jnp.finfo(dtype).tiny
    degenerate = (nx < mstep.min_points) | (ny < mstep.min_points) | (ax <= tiny) | (ay <= tiny)
    ax = jnp.where(ax > tiny, ax, 1.0)
    ay = jnp.where(ay > tiny, ay, 1.0)
    if not opts.normalize:
        cx = cy = 0.5 * (cx + cy)
        ax = ay = jnp.ones((), dtype)
    Xn = jnp.where(x_mask[:, None], (X - cx) / ax, 0.0)
    Yn = jnp.where(y_mask[:, None], (Y - cy) / ay, 0.0)
    degenerate = degenerate | ~_rank_ok(Xn - jnp.sum(Xn, 0) / jnp.maximum(nx, 1.0), x_mask, nx, 2)
    degenerate = degenerate | ~_rank_ok(Yn - jnp.sum(Yn, 0) / jnp.maximum(ny, 1.0), y_mask, ny,
                                        mstep.min_rank)
    failed = degenerate | nonfinite

    # --- initial sigma2: mean squared distance over all valid pairs (closed form) ---
    if opts.has_sigma2:
        s2 = sigma2_init / ax**2
    else:
        sx, sy = jnp.sum(Xn, 0), jnp.sum(Yn, 0)
        s2 = (ny * jnp.sum(Xn * Xn) + nx * jnp.sum(Yn * Yn) - 2.0 * sx @ sy) / (
            3.0 * jnp.maximum(nx * ny, 1.0))
    s2 = jnp.where(jnp.isfinite(s2) & (s2 > 0), s2, 1.0)

    n, m = X.shape[0], Y.shape[0]
    block = opts.block_size or auto_block_size(n, m)
    block = min(block, n)
    nby = -(-m // _TILE)
    use_trunc = opts.estep == "truncated" or (opts.estep == "auto" and nby >= _TRUNC_MIN_TILES)
    if use_trunc:
        # Morton order once (order does not change any sum); pad to whole tiles.
        px = morton_order(Xn, x_mask)
        py = morton_order(Yn, y_mask)
        nbx = -(-n // _TILE)
        Xn = jnp.pad(Xn[px], ((0, nbx * _TILE - n), (0, 0)))
        x_mask = jnp.pad(x_mask[px], (0, nbx * _TILE - n))
        Yn = jnp.pad(Yn[py], ((0, nby * _TILE - m), (0, 0)))
        y_mask = jnp.pad(y_mask[py], (0, nby * _TILE - m))
        k_tiles = max(1, min(nby, round(_TILE_FRACTION * nby)))
        n_over = max(1, round(_OVERFLOW_FRACTION * nbx))
        cxs, rxs, exs = tile_spheres(Xn.reshape(nbx, _TILE, 3), x_mask.reshape(nbx, _TILE))
        cys, rys, eys = tile_spheres(Yn.reshape(nby, _TILE, 3), y_mask.reshape(nby, _TILE))
    n_blocks = None
    if not opts.differentiable and not use_trunc:
        # blocks after the last valid target point are all masked (they add exactly zero):
        # the while loop's E-step skips them, a loop bound reverse mode could not differentiate
        last = jnp.max(jnp.where(x_mask, jnp.arange(n, dtype=jnp.int32), -1))
        n_blocks = (last + block) // block
    log_w = jnp.log(w) - jnp.log1p(-w) + jnp.log(jnp.maximum(ny, 1.0)) - jnp.log(
        jnp.maximum(nx, 1.0))

    def step(st: _State) -> _State:
        TY = Yn @ st.T.B.T + st.T.t
        log_c = 1.5 * jnp.log(2.0 * jnp.pi * st.sigma2) + log_w
        if use_trunc:
            bnorm = jnp.sqrt(jnp.sum(st.T.B**2))  # >= spectral norm: conservative radii
            d2, counts = tiles_needed(cxs, rxs, exs, cys @ st.T.B.T + st.T.t, bnorm * rys,
                                      eys, 2.0 * st.sigma2 * _CUTOFF)
            es = jax.lax.cond(
                jnp.sum(counts > k_tiles) <= n_over,
                lambda: estep_truncated(Xn, x_mask, TY, y_mask, st.sigma2, log_c, d2, counts,
                                        block_n=_TILE, block_m=_TILE, k_tiles=k_tiles,
                                        n_overflow=n_over),
                lambda: estep_dense(Xn, x_mask, TY, y_mask, st.sigma2, log_c, block_size=block))
        else:
            es = estep_dense(Xn, x_mask, TY, y_mask, st.sigma2, log_c, block_size=block,
                             n_blocks=n_blocks)
        ntol = jax.lax.stop_gradient(
            jnp.abs(es.nll - st.nll) / jnp.maximum(jnp.abs(es.nll), tiny))
        T, s2_new = mstep(moments(Xn, Yn, es))
        s2_new = jnp.maximum(s2_new, SIGMA2_MIN)
        finite = (jnp.all(jnp.isfinite(T.B)) & jnp.all(jnp.isfinite(T.t))
                  & jnp.all(jnp.isfinite(T.R)) & jnp.isfinite(s2_new)
                  & (jnp.sum(es.P1) > tiny))
        T = jax.tree.map(lambda a, b: jnp.where(finite, a, b), T, st.T)
        return _State(it=st.it + 1, T=T, sigma2=jnp.where(finite, s2_new, st.sigma2),
                      nll=es.nll, ntol=jnp.where(finite, ntol, st.ntol), bad=~finite)

    def active(st: _State):
        return (st.it < max_iter) & (st.ntol > tol) & ~st.bad

    init = _State(it=jnp.zeros((), jnp.int32), T=MStepParams.identity(dtype), sigma2=s2,
                  nll=jnp.asarray(jnp.inf, dtype), ntol=jnp.asarray(jnp.inf, dtype), bad=failed)
    if opts.differentiable:
        def scan_body(st, _):
            new = step(st)
            go = active(st)
            return jax.tree.map(lambda a, b: jnp.where(go, a, b), new, st), None

        final, _ = jax.lax.scan(scan_body, init, None, length=opts.max_iter)
    else:
        final = jax.lax.while_loop(active, step, init)

    converged = (final.ntol <= tol) & ~final.bad & ~failed
    usable = ~final.bad & ~failed
    status = jnp.where(
        nonfinite, SolverCode.NONFINITE,
        jnp.where(degenerate | final.bad, SolverCode.DEGENERATE,
                  jnp.where(converged | (tol <= 0), SolverCode.OK, SolverCode.MAX_ITER)))
    T = jax.tree.map(lambda a, b: jnp.where(usable, a, b), final.T, MStepParams.identity(dtype))
    # --- back to caller units ---
    k = ax / ay
    B = k * T.B
    t = ax * T.t + cx - B @ cy
    s = k * T.s
    ident = MStepParams.identity(dtype)
    B = jnp.where(usable, B, ident.B)
    t = jnp.where(usable, t, ident.t)
    s = jnp.where(usable, s, ident.s)
    # R and s as the M-step reported them (for affine: the polar factor found in normalized
    # units); a similarity's linear part is s R, as Transform.similarity builds it
    if mstep.name == "rigid":
        fit = Fit(A=s * T.R, t=t, R=T.R, s=s, kind="similarity")
    else:
        fit = Fit(A=B, t=t, R=T.R, s=s, kind="affine")
    return CPDResult(
        transform=fit, sigma2=jnp.where(usable, final.sigma2 * ax**2, s2 * ax**2),
        n_iter=final.it, converged=converged, status=status.astype(jnp.int32),
        method=mstep.name)
