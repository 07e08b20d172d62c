"""Bayesian uncertainty on the stem cutting point (thesis §3.3.5: the computed cutting point is
"a good first guess" that the end effector's sensors must verify).

A generative model of the scanned points (a CPD-like mixture around the transformed half cone,
with free pose, shape, noise and stem distance; :mod:`pepperjax.posterior._model`) gives a
jit-compiled log posterior. :func:`stem_posterior` fits it around the robot's registration with
a strategy object, like optimistix's solvers:

* :class:`Laplace` - MAP by optimistix BFGS, Hessian by ``jax.hessian``, a Gaussian carried to the
  cutting point by the delta method;
* :class:`Emcee` - emcee's ensemble sampler started at the MAP, with autocorrelation, acceptance
  and effective-sample-size diagnostics.

A cone is a misspecified model of a pepper, and a fit to an occluded, merged or split cluster
can be far off, so the model posterior alone is over-confident. A model-discrepancy term in the
fruit's local frame widens it: :class:`Discrepancy` (constant) or :class:`ScaleModel`, whose
scale grows with the fit's evidence features (:data:`FEATURES`: point count, visible share of the
model, residuals, DBSCAN flags, pose, ...), fitted per CPD method on training scenes by
:mod:`pepperjax.posterior.calibration` (``pepperjax calibration``).

The result, :class:`StemPosterior` (frame M and, given a transform, the platform frame P; mm),
has the mean, covariance, credible ellipsoids and P(capture) around the robot's cutting point;
:func:`needs_touch_check` turns it into a decision, :func:`posterior_columns` into the
``results.parquet`` columns of ``pepperjax estimate posterior=laplace|emcee|none``.
"""

from . import _calibration as calibration
from . import _figures as figures
from ._decision import (
    PosteriorSettings,
    needs_touch_check,
    platform_of,
    posterior_columns,
    posterior_of,
)
from ._discrepancy import Discrepancy, ScaleModel, fit_scale_model
from ._emcee import ChainTooShortWarning
from ._evidence import FEATURES, FitContext
from ._methods import Emcee, Laplace, stem_posterior
from ._miss import MissModel, fit_miss_model
from ._model import ModelOptions, StemPrior
from ._result import Diagnostics, Ellipsoid, PosteriorStatus, StemPosterior

__all__ = [
    "FEATURES",
    "ChainTooShortWarning",
    "Diagnostics",
    "Discrepancy",
    "Ellipsoid",
    "Emcee",
    "FitContext",
    "Laplace",
    "MissModel",
    "ModelOptions",
    "PosteriorSettings",
    "PosteriorStatus",
    "ScaleModel",
    "StemPosterior",
    "StemPrior",
    "calibration",
    "figures",
    "fit_miss_model",
    "fit_scale_model",
    "needs_touch_check",
    "platform_of",
    "posterior_columns",
    "posterior_of",
    "stem_posterior",
]
