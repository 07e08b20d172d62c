"""Result container and status codes of :func:`pepperjax.cpd.register`."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float, Int

__all__ = ["CPDResult", "Status"]


class Status:
    """Integer status codes of a CPD fit (``CPDResult.status``).

    ``OK`` (0)
        The relative change of the negative log-likelihood fell to ``tol`` (or, with ``tol <= 0``,
        all ``max_iter`` iterations that were asked for ran).
    ``MAX_ITER`` (1)
        ``max_iter`` iterations ran without reaching ``tol``; the transform is still usable.
    ``DEGENERATE`` (2)
        Too few valid points (< 3 rigid, < 4 affine), all points masked, a collinear (rigid) or
        planar (affine) point set, or the EM became non-finite; transform = identity fallback.
    ``NONFINITE`` (3)
        NaN or inf in a valid (unmasked) input point or in ``sigma2``; transform = identity
        fallback.
    """

    OK = 0
    MAX_ITER = 1
    DEGENERATE = 2
    NONFINITE = 3

    _NAMES = ("ok", "max_iter", "degenerate", "nonfinite")

    @classmethod
    def name(cls, code) -> str:
        """Human-readable name of a status code."""
        return cls._NAMES[int(code)]


class CPDResult(eqx.Module):
    """Transform found by CPD, in the caller's units (mm) and frames.

    Convention (Myronenko & Song 2010): target ``X`` fixed, model ``Y`` moving,
    rigid ``X ~ s R Y + t``, affine ``X ~ Y B^T + t``. ``B = s R`` for rigid; for affine ``R`` is
    the rotation factor of the polar decomposition of ``B`` and ``s = cbrt(|det B|)``. The thesis
    uses ``R``, ``t`` and ``s`` as eq. 3-22..3-24.

    Attributes
    ----------
    R : (3, 3) rotation (det +1).
    s : () scale.
    t : (3,) translation, mm.
    B : (3, 3) linear part of the transform.
    sigma2 : () final GMM variance, mm^2.
    n_iter : () EM iterations run.
    converged : () bool, relative NLL change <= tol.
    status : () int, a :class:`Status` code.
    method : static name of the M-step ("rigid", "affine").
    """

    R: Float[Array, "3 3"]
    s: Float[Array, ""]
    t: Float[Array, " 3"]
    B: Float[Array, "3 3"]
    sigma2: Float[Array, ""]
    n_iter: Int[Array, ""]
    converged: Bool[Array, ""]
    status: Int[Array, ""]
    method: str = eqx.field(static=True, default="rigid")

    @property
    def ok(self) -> Bool[Array, " ..."]:
        """True where the transform is usable (status ``OK`` or ``MAX_ITER``)."""
        return self.status <= Status.MAX_ITER

    def apply(self, points: Float[ArrayLike, "*batch 3"]) -> Float[Array, "*batch 3"]:
        """Map model points (frame of ``Y``) into the target frame: ``points @ B^T + t``."""
        points = jnp.asarray(points, dtype=self.B.dtype)
        return points @ self.B.T + self.t
