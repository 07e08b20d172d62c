"""FROZEN copy of ``pepperjax.cpd`` as of 2026-12-15 (commit a8be01b): the in-run baseline.

Not used by the pipeline; nothing in ``pepperjax.cpd`` imports it. The benchmarks time the
current ``pepperjax.cpd`` against this copy in the same run, and the
tests check that the current code gives the same fits within float32 tolerance. Never edit it
(apart from imports); replace it as a whole when a new baseline is wanted.

Coherent Point Drift registration (Myronenko & Song 2010) in JAX: rigid with scale, affine.

Public API: :func:`register`, :func:`register_batch`, :class:`CPDResult`, :class:`Status`, and
the M-step strategies :class:`Rigid`, :class:`Affine` (subclass :class:`MStep` to add a method).
"""

from ._methods import Affine, MStep, Rigid
from ._register import register, register_batch
from ._result import CPDResult, Status

__all__ = ["Affine", "CPDResult", "MStep", "Rigid", "Status", "register", "register_batch"]
