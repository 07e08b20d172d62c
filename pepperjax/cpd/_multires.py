"""Coarse-to-fine CPD: the first EM iterations on strided subsets of both point sets.

While ``sigma`` is large the GMM blurs the surface at the scale of ``sigma``, and a subset of
every ``stride``-th point gives nearly the same weighted moments at ``stride^2`` less cost. The
fine stage continues from the coarse transform and variance on the full sets: the model is
mapped by the coarse transform and registered again from the coarse ``sigma2`` in the target's
normalized units (no normalization of its own, so the centroids start where the coarse stage
left them), and the two transforms are composed. Rigid-with-scale and affine maps are closed
under composition, so this is EM resumed from the coarse state (with ``stride=1`` it gives the
iterates of :func:`register`). With ``stride > 1`` it is an approximation of exact EM: its
difference is measured in ``experiments/benchmark_cpd.py`` and bounded in the tests.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike

from .._errors import InputError
from ._methods import MStep
from ._register import register
from ._result import CPDResult

__all__ = ["register_coarse_to_fine"]


_BUCKET = 256  # subset sizes are rounded up to this (padding masked): few shapes to compile


def _subset(P, mask, stride: int, fixed: bool = False):
    """Every ``stride``-th valid point (concrete mask; padded with masked copies to a multiple of
    256 so that subsets of similar size share one compiled program; ``fixed``: to the size of
    every ``stride``-th row, so that every subset of a set's length shares one, for an E-step
    that stops after the last valid point) or every ``stride``-th row (traced)."""
    P = jnp.asarray(P)
    if mask is None:
        return P[::stride], None
    if isinstance(mask, jax.core.Tracer) or isinstance(P, jax.core.Tracer):
        return P[::stride], jnp.asarray(mask)[::stride]
    idx = np.flatnonzero(np.asarray(mask))[::stride]
    nv = len(idx)
    if nv == 0:
        return P[:1], jnp.zeros(1, bool)
    count = -(-P.shape[0] // stride) if fixed else nv
    size = -(-count // _BUCKET) * _BUCKET
    idx = np.concatenate([idx, np.full(size - nv, idx[0])])
    return P[idx], jnp.asarray(np.arange(size) < nv)


def check_schedule(
    stride: Any, coarse_iter: Any, names: tuple[str, str] = ("stride", "coarse_iter")
) -> None:
    """A coarse-to-fine schedule's ``stride`` (an int >= 1) and ``coarse_iter`` (an int >= 0);
    an :class:`InputError` naming ``names[0]`` / ``names[1]`` otherwise."""
    for name, v, lo in ((names[0], stride, 1), (names[1], coarse_iter, 0)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
            raise InputError(name, v, f"expected an int >= {lo}")


def register_coarse_to_fine(
    X: ArrayLike,
    Y: ArrayLike,
    method: str | MStep = "rigid",
    *,
    stride: int = 2,
    coarse_iter: int = 15,
    max_iter: int = 30,
    x_mask: ArrayLike | None = None,
    y_mask: ArrayLike | None = None,
    sigma2: float | ArrayLike | None = None,
    **kwargs: Any,
) -> CPDResult:
    """:func:`register` with its first ``coarse_iter`` iterations on every ``stride``-th point.

    Parameters
    ----------
    X, Y, method, max_iter, x_mask, y_mask, sigma2, **kwargs
        As :func:`register` (``max_iter`` counts both stages; ``kwargs`` go to both).
    stride : int >= 1
        Subsampling of both sets in the coarse stage (1: plain :func:`register` in two calls).
    coarse_iter : int >= 0
        Iterations of the coarse stage (0: plain :func:`register`).

    Returns
    -------
    CPDResult
        The composed transform, the fine stage's ``sigma2``/status, ``n_iter`` of both stages.
    """
    check_schedule(stride, coarse_iter)
    coarse_iter = min(int(coarse_iter), int(max_iter))
    if coarse_iter == 0:
        return register(X, Y, method, max_iter=max_iter, x_mask=x_mask, y_mask=y_mask,
                        sigma2=sigma2, **kwargs)
    # the while loop's dense E-step (tol > 0) stops after the last valid target point
    diff, tol = kwargs.get("differentiable"), kwargs.get("tol", 1e-5)
    while_loop = diff is False or (diff is None and not isinstance(tol, jax.core.Tracer)
                                   and float(np.asarray(tol)) > 0.0)
    dense = kwargs.get("estep", "dense") == "dense"
    Xs, xms = _subset(X, x_mask, stride, fixed=while_loop and dense)
    Ys, yms = _subset(Y, y_mask, stride)
    coarse = register(Xs, Ys, method, max_iter=coarse_iter, x_mask=xms, y_mask=yms,
                      sigma2=sigma2, **kwargs)
    dt = coarse.transform.t.dtype
    Xa = jnp.asarray(X, dt)
    cx, ax = _frame_of(Xa, x_mask) if kwargs.get("normalize", True) else (jnp.zeros(3, dt), 1.0)
    # The fine stage runs in the coarse stage's normalized target units with no normalization
    # of its own, so that EM resumes exactly where the coarse stage stopped: the same centroids
    # T(Y), the same sigma2, the same outlier constant and log-likelihood.
    Xn = (Xa - cx) / ax
    Yn = (coarse.transform.apply(jnp.asarray(Y, dt)) - cx) / ax
    kwargs["normalize"] = False
    fine = register(Xn, Yn, method, max_iter=max_iter - coarse_iter, x_mask=x_mask,
                    y_mask=y_mask, sigma2=coarse.sigma2 / ax**2, **kwargs)
    # back to caller units: T(p) = ax T'((p - cx) / ax) + cx, then after the coarse transform
    Tf = fine.transform
    Tf = eqx.tree_at(lambda T: T.t, Tf, ax * Tf.t + cx - Tf.A @ cx)
    return eqx.tree_at(lambda r: (r.transform, r.sigma2, r.n_iter), fine,
                       (Tf @ coarse.transform, fine.sigma2 * ax**2, fine.n_iter + coarse.n_iter))


def _frame_of(X, mask):
    """Centroid and RMS radius of the valid points, as :func:`register` normalizes them."""
    m = jnp.ones(X.shape[0], bool) if mask is None else jnp.asarray(mask).astype(bool)
    n = jnp.maximum(jnp.sum(m), 1)
    c = jnp.sum(jnp.where(m[:, None], X, 0.0), axis=0) / n
    r = jnp.sqrt(jnp.sum(jnp.where(m, jnp.sum((X - c) ** 2, axis=1), 0.0)) / n)
    ok = jnp.isfinite(r) & (r > 0)
    return jnp.where(jnp.all(jnp.isfinite(c)), c, 0.0), jnp.where(ok, r, 1.0)
