"""M-steps of CPD as small strategy objects (Myronenko & Song 2010, Fig. 2 and Fig. 3).

Every method maps the same weighted moments of one E-step (:class:`Moments`) to a new transform
and variance. Adding a method is adding one :class:`MStep` subclass and, optionally, a name in
``METHODS``.
"""

from __future__ import annotations

from typing import ClassVar, NamedTuple

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._estep import EStats

__all__ = ["METHODS", "Affine", "MStep", "MStepParams", "Moments", "Rigid", "moments"]


class MStepParams(NamedTuple):
    """The M-step's output inside the EM loop, ``x ~ B y + t`` (for rigid ``B = s R``), in the
    normalized units of the loop; the fit leaves it as a :class:`pepperjax.geometry.Transform`."""

    R: Float[Array, "3 3"]
    s: Float[Array, ""]
    t: Float[Array, " 3"]
    B: Float[Array, "3 3"]

    @staticmethod
    def identity(dtype) -> MStepParams:
        eye = jnp.eye(3, dtype=dtype)
        return MStepParams(R=eye, s=jnp.ones((), dtype), t=jnp.zeros(3, dtype), B=eye)


class Moments(NamedTuple):
    """Weighted moments of one E-step (centred at the weighted means)."""

    Np: Float[Array, ""]  # sum of P
    mu_x: Float[Array, " 3"]  # X^T Pt1 / Np
    mu_y: Float[Array, " 3"]  # Y^T P1 / Np
    A: Float[Array, "3 3"]  # sum_mn P_mn (x_n - mu_x)(y_m - mu_y)^T
    YPY: Float[Array, "3 3"]  # sum_m P1_m (y_m - mu_y)(y_m - mu_y)^T
    xPx: Float[Array, ""]  # sum_n Pt1_n |x_n - mu_x|^2


def moments(X: Float[Array, "N 3"], Y: Float[Array, "M 3"], st: EStats) -> Moments:
    """Centred moments from the E-step statistics (centring first keeps float32 accurate)."""
    Np = jnp.sum(st.P1)
    Nps = jnp.maximum(Np, jnp.finfo(X.dtype).tiny)
    mu_x = st.Pt1 @ X / Nps
    mu_y = st.P1 @ Y / Nps
    Yc = Y - mu_y
    Xc = X - mu_x
    A = (st.PX - st.P1[:, None] * mu_x[None, :]).T @ Yc
    YPY = (Yc * st.P1[:, None]).T @ Yc
    xPx = st.Pt1 @ jnp.sum(Xc * Xc, axis=1)
    return Moments(Np=Np, mu_x=mu_x, mu_y=mu_y, A=A, YPY=YPY, xPx=xPx)


class MStep(eqx.Module):
    """Strategy interface: closed-form M-step from :class:`Moments`.

    Subclasses set ``name``, ``min_points`` (fewer valid points in either set is degenerate) and
    ``min_rank`` (rank the model's covariance needs), and implement ``__call__``.
    """

    name: ClassVar[str] = "base"
    min_points: ClassVar[int] = 3
    min_rank: ClassVar[int] = 2

    def __call__(self, mo: Moments) -> tuple[MStepParams, Float[Array, ""]]:
        """Return the new transform and the new (unclamped) ``sigma2``."""
        raise NotImplementedError


class Rigid(MStep):
    """Rigid transform with scale, ``x ~ s R y + t`` (CPD Fig. 2).

    ``R = U diag(1, 1, det(U V^T)) V^T`` from the SVD ``A = U S V^T`` (the det correction keeps a
    proper rotation), ``s = tr(S C) / tr(YPY)``, ``t = mu_x - s R mu_y``,
    ``sigma2 = (xPx - s tr(S C)) / (Np D)``.
    """

    name: ClassVar[str] = "rigid"
    min_points: ClassVar[int] = 3
    min_rank: ClassVar[int] = 2

    def __call__(self, mo: Moments) -> tuple[MStepParams, Float[Array, ""]]:
        U, S, Vt = _svd(mo.A)
        dsign = jnp.sign(jnp.linalg.det(U @ Vt))
        dsign = jnp.where(dsign == 0, 1.0, dsign)
        C = jnp.stack([jnp.ones_like(dsign), jnp.ones_like(dsign), dsign])
        R = (U * C[None, :]) @ Vt
        trSC = jnp.sum(S * C)
        s = trSC / jnp.trace(mo.YPY)
        t = mo.mu_x - s * (R @ mo.mu_y)
        sigma2 = (mo.xPx - s * trSC) / (3.0 * mo.Np)
        return MStepParams(R=R, s=s, t=t, B=s * R), sigma2


class Affine(MStep):
    """Affine transform, ``x ~ B y + t`` (CPD Fig. 3).

    ``B = A YPY^-1``, ``t = mu_x - B mu_y``, ``sigma2 = (xPx - tr(A B^T)) / (Np D)``; reported
    ``R`` = polar rotation of ``B``, ``s = cbrt(|det B|)``.
    """

    name: ClassVar[str] = "affine"
    min_points: ClassVar[int] = 4
    min_rank: ClassVar[int] = 3

    def __call__(self, mo: Moments) -> tuple[MStepParams, Float[Array, ""]]:
        B = jnp.linalg.solve(mo.YPY.T, mo.A.T).T
        t = mo.mu_x - B @ mo.mu_y
        sigma2 = (mo.xPx - jnp.sum(mo.A * B)) / (3.0 * mo.Np)
        R, s = polar_rotation_scale(B)
        return MStepParams(R=R, s=s, t=t, B=B), sigma2


def polar_rotation_scale(B: Float[Array, "3 3"]) -> tuple[Float[Array, "3 3"], Float[Array, ""]]:
    """Rotation factor (det +1) of the polar decomposition of ``B`` and ``cbrt(|det B|)``."""
    U, _, Vt = _svd(B)
    dsign = jnp.sign(jnp.linalg.det(U @ Vt))
    dsign = jnp.where(dsign == 0, 1.0, dsign)
    C = jnp.stack([jnp.ones_like(dsign), jnp.ones_like(dsign), dsign])
    return (U * C[None, :]) @ Vt, jnp.cbrt(jnp.abs(jnp.linalg.det(B)))


def _svd(a: Float[Array, "3 3"]) -> tuple[Array, Array, Array]:
    """SVD that answers NaN for a non-finite matrix (XLA's CPU SVD never returns on inf)."""
    ok = jnp.all(jnp.isfinite(a))
    U, S, Vt = jnp.linalg.svd(jnp.where(ok, a, jnp.eye(3, dtype=a.dtype)))
    return jnp.where(ok, U, jnp.nan), jnp.where(ok, S, jnp.nan), jnp.where(ok, Vt, jnp.nan)


METHODS: dict[str, type[MStep]] = {"rigid": Rigid, "affine": Affine}
