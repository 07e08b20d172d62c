"""Fruit models beyond the half cone, and their fit jointly with the pose.

Public API: :class:`Superellipsoid` (a tapered superellipsoid behind the
:class:`pepperjax.models.FruitModel` protocol), :func:`fit_shape_pose` (shape and pose by a robust
least-squares fit started from CPD) with its :class:`ShapePrior` and :class:`JointFit`, the shape
coordinates :func:`shape_coords` / :func:`shape_from_coords`, the pipeline model
:class:`JointSuperellipsoid` (built by :func:`superellipsoid_model`, the ``model=superellipsoid``
config) with the twin population's prior :data:`TWIN_PRIOR` (:func:`population_prior`,
:func:`fruit_surface_samples`), and the Laplace posterior of the joint fit
:func:`joint_laplace` (:class:`JointLaplace`; ``posterior=laplace`` with this model).
"""

from ._joint import JointFit, ShapePrior, fit_shape_pose, shape_coords, shape_from_coords
from ._model import (
    TWIN_PRIOR,
    JointSuperellipsoid,
    fruit_surface_samples,
    population_prior,
    superellipsoid_model,
)
from ._posterior import JointLaplace, joint_laplace
from ._superellipsoid import Superellipsoid

__all__ = [
    "TWIN_PRIOR",
    "JointFit",
    "JointLaplace",
    "JointSuperellipsoid",
    "ShapePrior",
    "Superellipsoid",
    "fit_shape_pose",
    "fruit_surface_samples",
    "joint_laplace",
    "population_prior",
    "shape_coords",
    "shape_from_coords",
    "superellipsoid_model",
]
