"""Fruit models beyond the half cone, and their fit jointly with the pose.

Public API: :class:`Superellipsoid` (a tapered superellipsoid behind the
:class:`pepperjax.models.FruitModel` protocol), :func:`fit_shape_pose` (shape and pose by a robust
least-squares fit started from CPD) with its :class:`ShapePrior` and :class:`JointFit`, and the
shape coordinates :func:`shape_coords` / :func:`shape_from_coords`.
"""

from ._joint import JointFit, ShapePrior, fit_shape_pose, shape_coords, shape_from_coords
from ._superellipsoid import Superellipsoid

__all__ = [
    "JointFit",
    "ShapePrior",
    "Superellipsoid",
    "fit_shape_pose",
    "shape_coords",
    "shape_from_coords",
]
