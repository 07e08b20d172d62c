r"""Model-discrepancy terms on the cutting point: constant, or growing with the evidence.

A cone is a misspecified model of a pepper, and the pipeline's fit can be poor (occluded, merged
or split clusters), so the cutting point's error is not the model posterior's alone:
``cp_true = cp_model + Q e`` with ``Q = (e_depth, e_side, e_axis)`` the fruit's local frame
(:func:`pepperjax.posterior._model.local_frame`) and ``e ~ N(b, diag(s^2))``.

* :class:`Discrepancy` - ``b`` and ``s`` constant (the same for every fruit).
* :class:`ScaleModel` - a heteroscedastic term: ``b`` constant, and per axis ``a``::

      log s_a(x) = c_a + beta . z(x),     z = (x - x_mean) / x_scale

  with ``x`` the fit's evidence features (:mod:`pepperjax.posterior._evidence`: how many points,
  how much of the model they show, the fit's residuals, the DBSCAN flags, the pose, ...). The
  parameters are fitted by :func:`fit_scale_model` on training fruits with known truths, by
  maximum a posteriori estimation of the hierarchical model::

      r_i | lambda_i ~ N(b, lambda_i diag(s(x_i)^2) + V_i),   beta ~ N(0, ridge^-1),
      lambda_i ~ InvGamma(dof / 2, dof / 2),

  where ``r_i = Q_i^T (truth_i - mean_i)`` is the residual of fruit ``i`` in its local frame and
  ``V_i`` its model posterior covariance (there). ``lambda_i`` is a per-fit scale the features
  do not explain (a hierarchical term): marginalized, it makes ``r_i`` a multivariate t with
  ``dof`` degrees of freedom and scale ``S_i = diag(s^2) + V_i`` (``lambda`` is taken to scale
  ``V_i`` too, which is small next to ``s``). Its credible ellipsoids have the radius
  ``3 F_{3, dof}^{-1}(level)`` (:func:`radius2`), not the chi-square's: the misses of a
  registration are heavy-tailed. The fit is a point estimate (type-II maximum
  likelihood of ``c, b`` with a Gaussian prior on ``beta``), not a full posterior over them: with
  ~100 training fruits per method their uncertainty is small next to ``s``. A global factor
  ``k`` on ``s`` (a one-parameter conformal step, :func:`fit_scale_model` ``level``) then makes
  the training coverage of the ``level`` ellipsoid exact; that step is frequentist.

* Mondrian (group-conditional) conformal step: the fruits are split into ``G`` groups by their
  own risk score ``eta = beta . z(x)`` (the features' part of ``log s``, so the group is what the
  measurement shows; no truth label is read at prediction time), at training quantiles
  ``group_edges``; each group gets its own factor ``k_g`` and tails ``dof_g``, chosen on its
  training fruits as the global step does (with the finite-sample correction
  ``ceil((n + 1) level) / n``). A single ``k`` under-covers the worst-seen fruits (heavily
  occluded ones, whose misses are the grossest) and over-covers the best-seen; per group it
  does not.

* Two-scale tails (``tails="mixture"``, shipped): within a group the errors are a core of fits
  of the fruit (a few mm) plus gross misses (the wrong object, 40+ mm), which one Student t
  cannot hold at both the 50 % and the 90 % quantile. The per-fit scale ``lambda_i`` then takes
  two values instead of an inverse-gamma draw::

      lambda_i = 1 (fit of the fruit, prob. 1 - w_g)  or  rho_g^2 (gross miss, prob. w_g),
      r_i ~ (1 - w_g) N(b, S_i) + w_g N(b, rho_g^2 S_i),   S_i = k_g^2 diag(s(x_i)^2) + V_i,

  a proper likelihood and predictive (a discrete scale mixture of normals, as the t is a
  continuous one). Both components share the shape ``S_i``, so the density falls with the
  Mahalanobis distance ``m2 = d^T S^-1 d`` and the highest-density regions stay ellipsoids, of
  radius ``G^-1(level)``, ``G(m) = (1 - w) F_chi2_3(m) + w F_chi2_3(m / rho^2)``
  (:func:`radius2`). Per group, ``k_g`` and ``rho_g`` are set so that the training 50 % and 90 %
  regions cover exactly their finite-sample targets (conformal, frequentist), and ``w_g`` is
  the maximum-likelihood weight under those two constraints (:func:`_fit_mixture`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Float
from scipy import optimize, special, stats

from .._errors import InputError

__all__ = ["Discrepancy", "ScaleModel", "fit_scale_model", "radius2", "scale_factors"]


class Tails(NamedTuple):
    """The radial law of the cutting point's error in its scale matrix ``S`` (module docstring):
    Gaussian (defaults), a multivariate t (``dof`` finite), or the two-scale mixture
    ``(1 - gross_weight) N(0, S) + gross_weight N(0, gross_ratio^2 S)``. Fields are floats, or
    arrays of one value per fruit."""

    dof: Any = math.inf
    gross_weight: Any = 0.0
    gross_ratio: Any = 1.0

    def inflation(self) -> Any:
        """Covariance over scale matrix: ``dof / (dof - 2)`` (t), ``1 - w + w rho^2`` (mixture)."""
        dof = np.asarray(self.dof, float)
        w, rho = np.asarray(self.gross_weight, float), np.asarray(self.gross_ratio, float)
        t = np.where(np.isfinite(dof), dof / np.where(np.isfinite(dof), dof - 2.0, 1.0), 1.0)
        return t * (1.0 - w + w * rho**2)


@dataclasses.dataclass(frozen=True)
class Discrepancy:
    """A constant discrepancy term: bias and per-axis standard deviation (depth, side, axis), mm.

    ``Discrepancy()`` is no term at all (the model posterior alone).
    """

    bias_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)
    std_mm: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        b, s = np.asarray(self.bias_mm, float), np.asarray(self.std_mm, float)
        if b.shape != (3,) or s.shape != (3,) or np.any(s < 0) or not np.all(np.isfinite(b)):
            raise InputError(
                "discrepancy",
                (self.bias_mm, self.std_mm),
                "bias_mm and std_mm must be 3 finite values, std_mm >= 0",
            )
        object.__setattr__(self, "bias_mm", tuple(float(v) for v in b))
        object.__setattr__(self, "std_mm", tuple(float(v) for v in s))

    @property
    def dof(self) -> float:
        """Gaussian: infinite degrees of freedom."""
        return math.inf

    def terms(self, features: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(bias (3,), std (3,))`` in the local frame (mm); ``features`` are ignored."""
        return np.asarray(self.bias_mm), np.asarray(self.std_mm)

    def dof_of(self, features: np.ndarray | None = None) -> float:
        """Gaussian: infinite degrees of freedom for every fruit."""
        return math.inf

    def tails_of(self, features: np.ndarray | None = None) -> Tails:
        """Gaussian: no t, no gross-miss component."""
        return Tails()

    def to_config(self) -> dict[str, Any]:
        return {"kind": "constant", "bias_mm": list(self.bias_mm), "std_mm": list(self.std_mm)}


@dataclasses.dataclass(frozen=True)
class ScaleModel:
    """A discrepancy whose scale grows with the evidence against the fit (module docstring).

    Attributes
    ----------
    features : tuple of str
        Names of the evidence features it reads (:data:`pepperjax.posterior._evidence.FEATURES`
        or a subset), in this order.
    bias_mm : (3,)
        ``b`` (depth, side, axis), mm.
    log_std0 : (3,)
        ``c_a`` (log mm), per axis.
    weights : (F,)
        ``beta`` on the standardized features (shared by the three axes).
    x_mean, x_scale : (F,)
        Standardization of the features (training means and standard deviations).
    k : float
        Global factor on ``s`` (conformal step).
    max_log_std : float
        Cap on ``log s`` (mm): a feature far outside the training range cannot blow up the
        region beyond ``exp(max_log_std)`` mm.
    dof : float
        Degrees of freedom (> 2) of the multivariate t the per-fit scale's marginal gives;
        ``inf``: Gaussian.
    group_edges : (G - 1,)
        Ascending edges on ``eta`` (module docstring) of the Mondrian groups; empty: one group
        (``k``, ``dof``).
    group_k, group_dof : (G,)
        Each group's factor and tails (replace ``k`` and ``dof`` for its fruits).
    tails : {"t", "mixture"}
        The per-fit scale's law: inverse gamma (a multivariate t of ``dof``) or two-valued
        (the two-scale mixture of ``gross_weight``, ``gross_ratio``; ``dof`` must be inf).
    gross_weight, gross_ratio : float
        Mixture (one group): the gross-miss component's weight ``w`` and scale ratio ``rho``.
    group_weight, group_ratio : (G,)
        Mixture, per Mondrian group (replace ``gross_weight``, ``gross_ratio``).
    """

    features: tuple[str, ...]
    bias_mm: tuple[float, float, float]
    log_std0: tuple[float, float, float]
    weights: tuple[float, ...]
    x_mean: tuple[float, ...]
    x_scale: tuple[float, ...]
    k: float = 1.0
    max_log_std: float = math.log(150.0)
    dof: float = math.inf
    group_edges: tuple[float, ...] = ()
    group_k: tuple[float, ...] = ()
    group_dof: tuple[float, ...] = ()
    tails: str = "t"
    gross_weight: float = 0.0
    gross_ratio: float = 1.0
    group_weight: tuple[float, ...] = ()
    group_ratio: tuple[float, ...] = ()

    def __post_init__(self):
        f = len(self.features)
        for name in ("weights", "x_mean", "x_scale"):
            if len(getattr(self, name)) != f:
                raise InputError(name, getattr(self, name), f"needs {f} values (one per feature)")
        if len(self.bias_mm) != 3 or len(self.log_std0) != 3:
            raise InputError("bias_mm/log_std0", (self.bias_mm, self.log_std0), "need 3 values")
        if not np.all(np.asarray(self.x_scale, float) > 0):
            raise InputError("x_scale", self.x_scale, "must be > 0")
        if not self.k > 0:
            raise InputError("k", self.k, "must be > 0")
        if not float(self.dof) > 2:
            raise InputError("dof", self.dof, "must be > 2 (a finite variance) or inf")
        object.__setattr__(self, "dof", float(self.dof))
        g = len(self.group_edges) + 1 if self.group_edges else 0
        if (len(self.group_k), len(self.group_dof)) != (g, g):
            raise InputError(
                "group_k/group_dof",
                (self.group_k, self.group_dof),
                f"need {g} values each (one per group of group_edges)",
            )
        if np.any(np.diff(np.asarray(self.group_edges, float)) < 0):
            raise InputError("group_edges", self.group_edges, "must be ascending")
        if g and not (
            np.all(np.asarray(self.group_k) > 0) and np.all(np.asarray(self.group_dof) > 2)
        ):
            raise InputError(
                "group_k/group_dof", (self.group_k, self.group_dof), "need k > 0, dof > 2"
            )
        if self.tails not in ("t", "mixture"):
            raise InputError("tails", self.tails, "must be 't' or 'mixture'")
        if self.tails == "mixture":
            gw = (len(self.group_weight), len(self.group_ratio))
            if gw != ((g, g) if g else (0, 0)):
                raise InputError("group_weight/group_ratio", gw, f"need {g} values each")
            w = np.asarray([self.gross_weight, *self.group_weight], float)
            rho = np.asarray([self.gross_ratio, *self.group_ratio], float)
            if np.any((w < 0) | (w >= 1)) or np.any(rho < 1):
                raise InputError("gross_weight/gross_ratio", (w, rho), "need 0 <= w < 1, rho >= 1")
            if not math.isinf(self.dof) or not np.all(np.isinf(np.asarray(self.group_dof))):
                raise InputError("dof", (self.dof, self.group_dof), "a mixture needs dof = inf")
        elif self.group_weight or self.group_ratio or self.gross_weight:
            raise InputError("tails", self.tails, "gross_weight/group_weight need tails=mixture")
        for name in ("features", "bias_mm", "log_std0", "weights", "x_mean", "x_scale",
                     "group_edges", "group_k", "group_dof", "group_weight",
                     "group_ratio"):  # fmt: skip
            v = getattr(self, name)
            object.__setattr__(self, name, tuple(v if name == "features" else map(float, v)))
        object.__setattr__(self, "gross_weight", float(self.gross_weight))
        object.__setattr__(self, "gross_ratio", float(self.gross_ratio))

    def eta(self, features: np.ndarray) -> np.ndarray:
        """The risk score ``beta . z(x)`` (the features' part of ``log s``): ``()`` or ``(N,)``."""
        x = np.asarray(features, float)
        z = (x - np.asarray(self.x_mean)) / np.asarray(self.x_scale)
        z = np.clip(np.nan_to_num(z, nan=0.0), -6.0, 6.0)  # unseen values: at most 6 sd out
        return np.asarray(z @ np.asarray(self.weights))

    def group(self, features: np.ndarray) -> np.ndarray:
        """Mondrian group of each fruit (``()`` or ``(N,)`` int; 0 without groups)."""
        return np.asarray(
            np.searchsorted(np.asarray(self.group_edges), self.eta(features), side="right")
        )

    def _k_dof(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not self.group_edges:
            shape = self.eta(features).shape
            return np.full(shape, self.k), np.full(shape, self.dof)
        g = self.group(features)
        return np.asarray(np.asarray(self.group_k)[g]), np.asarray(np.asarray(self.group_dof)[g])

    def log_std(self, features: np.ndarray) -> np.ndarray:
        """``log s`` (mm) for features ``(F,)`` or ``(N, F)``: shape ``(3,)`` or ``(N, 3)``."""
        k, _ = self._k_dof(features)
        out = np.asarray(self.log_std0) + (self.eta(features) + np.log(k))[..., None]
        return np.minimum(out, self.max_log_std)

    def dof_of(self, features: np.ndarray) -> np.ndarray:
        """Degrees of freedom of the t for features ``(F,)`` or ``(N, F)`` (its group's)."""
        return self._k_dof(features)[1]

    def tails_of(self, features: np.ndarray) -> Tails:
        """The fruit's (its group's) :class:`Tails`, arrays of shape ``()`` or ``(N,)``."""
        dof = self.dof_of(features)
        if self.tails == "t":
            return Tails(dof, np.zeros(dof.shape), np.ones(dof.shape))
        if not self.group_edges:
            return Tails(dof, np.full(dof.shape, self.gross_weight),
                         np.full(dof.shape, self.gross_ratio))  # fmt: skip
        g = self.group(features)
        return Tails(dof, np.asarray(self.group_weight)[g], np.asarray(self.group_ratio)[g])

    def terms(self, features: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """``(bias (3,), std (3,))`` in the local frame (mm) for one fruit's features."""
        if features is None:
            raise InputError("features", None, "a ScaleModel needs the fit's evidence features")
        return np.asarray(self.bias_mm), np.exp(self.log_std(features))

    def to_config(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d = {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}
        return {"kind": "scale_model", **d}


def discrepancy_from_config(cfg: Mapping[str, Any] | None) -> Discrepancy | ScaleModel:
    """A term from its config mapping (``kind: constant | scale_model``; see ``to_config``)."""
    d = dict(cfg or {})
    kind = str(d.pop("kind", "constant"))
    try:
        if kind == "constant":
            bias, std = d.get("bias_mm", (0, 0, 0)), d.get("std_mm", (0, 0, 0))
            return Discrepancy(tuple(bias), tuple(std))
        if kind == "scale_model":
            return ScaleModel(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()})
    except TypeError as err:
        raise InputError("discrepancy", cfg, f"unknown or missing keys: {err}") from err
    raise InputError("discrepancy.kind", kind, "must be 'constant' or 'scale_model'")


# ----------------------------------------------------------------------------------------------
# fitting


_MAX_LOG_DOF = 7.0  # dof <= 2 + e^7 ~ 1100: Gaussian for all purposes
_MIN_DOF = 2.5  # the calibrated tails: a finite covariance, at most 5x the scale matrix


def _dof(param):
    return 2.0 + jnp.exp(jnp.clip(param, -4.0, _MAX_LOG_DOF))


def _nll(params, args):
    """Negative log posterior of the scale model (module docstring), per fruit: the Gaussian,
    or with ``heavy`` the multivariate t of the marginalized per-fit scale."""
    r, V, Z, ridge, heavy = args
    f = Z.shape[1]
    b, c, beta = params[:3], params[3:6], params[6 : 6 + f]
    nu = _dof(params[6 + f])
    s2 = jnp.exp(2.0 * (c[None, :] + (Z @ beta)[:, None]))  # (N, 3)
    S = V + jax.vmap(jnp.diag)(s2)
    d = r - b
    L = jnp.linalg.cholesky(S)
    y = jax.scipy.linalg.solve_triangular(L, d[..., None], lower=True)[..., 0]
    logdet = 2.0 * jnp.sum(jnp.log(jnp.diagonal(L, axis1=1, axis2=2)), axis=1)
    m2 = jnp.sum(y * y, axis=1)
    gauss = 0.5 * m2
    student = (
        0.5 * (nu + 3.0) * jnp.log1p(m2 / nu)
        - jax.scipy.special.gammaln(0.5 * (nu + 3.0))
        + jax.scipy.special.gammaln(0.5 * nu)
        + 1.5 * jnp.log(nu * jnp.pi)
        - 1.5 * jnp.log(2.0 * jnp.pi)
    )
    nll = jnp.where(heavy, student, gauss) + 0.5 * logdet
    return jnp.mean(nll) + 0.5 * ridge * jnp.sum(beta * beta) / r.shape[0]


@jax.jit
def _fit_core(p0, r, V, Z, ridge, heavy):
    sol = optx.minimise(
        _nll,
        optx.BFGS(rtol=1e-7, atol=1e-7),
        p0,
        args=(r, V, Z, ridge, heavy),
        max_steps=2000,
        throw=False,
    )
    return sol.value, sol.result == optx.RESULTS.successful


def radius2(
    level: float, dof: float = math.inf, gross_weight: float = 0.0, gross_ratio: float = 1.0
) -> float:
    """Squared Mahalanobis radius of the ``level`` region in its scale matrix ``S``: of a 3D
    Gaussian (``dof`` inf: chi-square quantile), a multivariate t (``3 F(3, dof)`` quantile) or
    the two-scale mixture ``(1 - w) N(0, S) + w N(0, rho^2 S)`` (``gross_weight`` w > 0,
    ``gross_ratio`` rho: the root of ``(1 - w) F(m) + w F(m / rho^2) = level``, F the
    chi-square's CDF with 3 degrees of freedom)."""
    if not 0.0 < level < 1.0:
        raise InputError("level", level, "must be in (0, 1)")
    return _radius2(float(level), float(dof), float(gross_weight), float(gross_ratio))


@functools.lru_cache(maxsize=4096)
def _radius2(level: float, dof: float, w: float, rho: float) -> float:
    if w > 0.0 and rho > 1.0:
        if not math.isinf(dof):
            raise InputError("dof", dof, "a two-scale mixture has Gaussian components (dof inf)")
        lo, hi = stats.chi2.ppf(level, 3), rho**2 * stats.chi2.ppf(level, 3)
        F = lambda m: special.gammainc(1.5, 0.5 * m)  # noqa: E731  (chi-square CDF, 3 dof)
        g = lambda m: (1 - w) * F(m) + w * F(m / rho**2) - level  # noqa: E731
        return float(optimize.brentq(g, lo, hi, xtol=1e-10, rtol=1e-12))
    if math.isinf(dof):
        return float(stats.chi2.ppf(level, 3))
    return float(3.0 * stats.f.ppf(level, 3, dof))


def scale_factors(rng: np.random.Generator, n: int, tails: Tails) -> np.ndarray:
    """Per-draw factors turning unit-covariance normal draws into draws of unit covariance under
    ``tails`` (scalar fields): ``sqrt((dof - 2) / chi2_dof)`` for a t, ``sqrt(lambda / (1 - w +
    w rho^2))`` with ``lambda = rho^2`` (prob. w) or 1 for the mixture; ones for a Gaussian."""
    dof, w, rho = (float(v) for v in tails)
    f = np.ones(n)
    if not math.isinf(dof):
        f = np.sqrt((dof - 2.0) / rng.chisquare(dof, n))
    if w > 0.0 and rho > 1.0:
        lam = np.where(rng.random(n) < w, rho**2, 1.0)
        f = f * np.sqrt(lam / (1.0 - w + w * rho**2))
    return f


def mahalanobis2_local(
    residuals: Float[np.ndarray, "N 3"],
    base_cov: Float[np.ndarray, "N 3 3"],
    bias: np.ndarray,
    std: Float[np.ndarray, "N 3"],
) -> np.ndarray:
    """Squared Mahalanobis distances of local-frame residuals under ``V + diag(std^2)``."""
    S = np.asarray(base_cov, float) + np.einsum("na,ab->nab", np.asarray(std) ** 2, np.eye(3))
    d = np.asarray(residuals, float) - np.asarray(bias, float)
    return np.einsum("na,na->n", d, np.linalg.solve(S, d[..., None])[..., 0])


def fit_scale_model(
    residuals: Float[np.ndarray, "N 3"],
    base_cov: Float[np.ndarray, "N 3 3"],
    features: Float[np.ndarray, "N F"],
    names: Sequence[str],
    *,
    ridge: float = 1.0,
    level: float | None = 0.9,
    heavy_tails: bool = True,
    n_groups: int = 1,
    min_group: int = 20,
    tails: str = "t",
) -> ScaleModel:
    """Fit a :class:`ScaleModel` on training fruits (MAP by optimistix BFGS, module docstring).

    Parameters
    ----------
    residuals : (N, 3)
        ``Q^T (truth - mean)`` of each training fruit (mm, local frame).
    base_cov : (N, 3, 3)
        Each fruit's model posterior covariance in its local frame (``Q^T cov Q``, mm^2).
    features : (N, F)
        Evidence features (non-finite entries are set to the training mean).
    names : sequence of str
        The features' names.
    ridge : float
        Precision of the Gaussian prior on the standardized weights ``beta``.
    level : float or None
        Conformal step: rescale ``s`` by ``k`` so that the training fruits' ``level`` ellipsoids
        cover exactly ``level`` (bisection), and (``heavy_tails``) choose ``dof`` in
        ``[2.5, inf]`` so that the 50 % ellipsoids cover as close to 50 % as they can; None keeps
        ``k = 1`` and the maximum-likelihood ``dof``.
    heavy_tails : bool
        A multivariate t (the per-fit scale marginalized) with ``dof`` degrees of freedom;
        False: Gaussian (``dof`` infinite). The feature weights are fitted by maximum a
        posteriori under the t likelihood either way when True (robust to gross misses).
    n_groups : int
        Mondrian conformal step (module docstring): this many groups at training quantiles of
        ``eta``, each with its own ``k`` and ``dof`` (fewer when a group would hold fewer than
        ``min_group`` fruits); 1: the global step only.
    tails : {"t", "mixture"}
        The tails of each group: a t (``dof_g`` by the 50 % region, as above) or the two-scale
        mixture (module docstring; ``k_g, rho_g`` by the 50 and 90 % regions, ``w_g`` by
        maximum likelihood, :func:`_fit_mixture`). The weights ``beta`` (and so the groups)
        come from the t likelihood's MAP either way (robust to the gross misses).
    """
    if tails not in ("t", "mixture"):
        raise InputError("tails", tails, "must be 't' or 'mixture'")
    r = np.asarray(residuals, float)
    V = np.asarray(base_cov, float)
    X = np.asarray(features, float)
    n = r.shape[0]
    if r.shape != (n, 3) or V.shape != (n, 3, 3) or X.ndim != 2 or X.shape[0] != n:
        raise InputError(
            "residuals/base_cov/features",
            (r.shape, V.shape, X.shape),
            "need shapes (N, 3), (N, 3, 3), (N, F)",
        )
    if len(names) != X.shape[1]:
        raise InputError("names", names, f"needs {X.shape[1]} names")
    if n < 3 * (X.shape[1] + 2):
        raise InputError("residuals", n, f"too few training fruits for {X.shape[1]} features")
    X = np.where(np.isfinite(X), X, np.nanmean(np.where(np.isfinite(X), X, np.nan), axis=0))
    mu = X.mean(axis=0)
    sd = X.std(axis=0)
    sd = np.where(sd > 1e-9, sd, 1.0)
    Z = (X - mu) / sd
    bias0 = np.median(r, axis=0)
    c0 = np.log(np.maximum(np.std(r - bias0, axis=0), 1e-3))
    p0 = np.concatenate([bias0, c0, np.zeros(X.shape[1]), [math.log(3.0)]])
    dt = jnp.float64 if jax.config.jax_enable_x64 else jnp.float32
    p, _ = _fit_core(
        jnp.asarray(p0, dt),
        jnp.asarray(r, dt),
        jnp.asarray(V, dt),
        jnp.asarray(Z, dt),
        jnp.asarray(float(ridge), dt),
        jnp.asarray(bool(heavy_tails)),
    )
    p = np.asarray(p, float)
    if not np.all(np.isfinite(p)):
        raise InputError("residuals", n, "the scale-model fit did not converge to finite values")
    f = X.shape[1]
    dof = float(_dof(p[6 + f])) if heavy_tails else math.inf
    model = ScaleModel(
        tuple(names),
        tuple(p[:3]),
        tuple(p[3:6]),
        tuple(p[6 : 6 + f]),
        tuple(mu),
        tuple(sd),
        dof=dof,
    )
    if level is None:
        return model
    s1 = np.exp(model.log_std(X))
    bias = np.asarray(model.bias_mm)

    n_groups = int(min(n_groups, n // max(int(min_group), 1)))
    if tails == "mixture":
        model = dataclasses.replace(model, dof=math.inf, tails="mixture")
        if n_groups <= 1:
            k, w, rho = _fit_mixture(r, V, bias, s1, level)
            return dataclasses.replace(model, k=k, gross_weight=w, gross_ratio=rho)
    else:
        k, dof = _conformal(r, V, bias, s1, level, heavy_tails)
        model = dataclasses.replace(model, k=k, dof=dof)
    if n_groups <= 1:
        return model
    eta = model.eta(X)
    edges = np.quantile(eta, np.arange(1, n_groups) / n_groups)
    g = np.searchsorted(edges, eta, side="right")
    if tails == "mixture":
        ks, ws, rhos = zip(
            *(_fit_mixture(r[g == j], V[g == j], bias, s1[g == j], level)
              for j in range(n_groups)),
            strict=True,
        )  # fmt: skip
        return dataclasses.replace(
            model, group_edges=tuple(edges), group_k=ks, group_dof=(math.inf,) * n_groups,
            group_weight=ws, group_ratio=rhos,
        )  # fmt: skip
    ks, dofs = zip(
        *(_conformal(r[g == j], V[g == j], bias, s1[g == j], level, heavy_tails)
          for j in range(n_groups)),
        strict=True,
    )  # fmt: skip
    return dataclasses.replace(model, group_edges=tuple(edges), group_k=ks, group_dof=dofs)


def _conformal(
    r: np.ndarray, V: np.ndarray, bias: np.ndarray, s1: np.ndarray, level: float, heavy: bool
) -> tuple[float, float]:
    """``(k, dof)`` of the two-level conformal step on these fruits: ``k`` makes the ``level``
    coverage (finite-sample corrected: ``ceil((n + 1) level) / n``, at most 1) exact; ``dof``
    (the shape of the tails, ``heavy``) brings the 50 % region's coverage nearest 50 %."""
    n = len(r)
    target = min(math.ceil((n + 1) * level) / n, 1.0)

    def coverage(k: float, nu: float, q: float) -> float:
        return float(np.mean(mahalanobis2_local(r, V, bias, k * s1) <= radius2(q, nu)))

    def solve_k(nu: float) -> float:
        lo, hi = 0.02, 1.0
        while coverage(hi, nu, level) < target and hi < 256:
            hi *= 2.0
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if coverage(mid, nu, level) < target else (lo, mid)
        return hi

    if not heavy:
        return float(solve_k(math.inf)), math.inf
    grid = [math.inf, *list(np.exp(np.linspace(math.log(200.0), math.log(_MIN_DOF), 40)))]
    best = min(grid, key=lambda nu: abs(coverage(solve_k(nu), nu, 0.5) - 0.5))
    return float(solve_k(best)), float(best)


_MIX_WEIGHTS = tuple(float(w) for w in np.round(np.arange(0.02, 0.81, 0.02), 2))
_MAX_RATIO = 60.0


def _mixture_loglik(m2: np.ndarray, logdet: np.ndarray, w: float, rho: float) -> float:
    """Log likelihood of residuals of squared Mahalanobis distances ``m2`` in scale matrices of
    log-determinants ``logdet`` under ``(1 - w) N(0, S) + w N(0, rho^2 S)`` (3D)."""
    core = np.log1p(-w) - 0.5 * m2
    gross = np.log(w) - 3.0 * np.log(rho) - 0.5 * m2 / rho**2
    return float(np.sum(np.logaddexp(core, gross) - 0.5 * logdet - 1.5 * np.log(2 * np.pi)))


def _fit_mixture(
    r: np.ndarray, V: np.ndarray, bias: np.ndarray, s1: np.ndarray, level: float
) -> tuple[float, float, float]:
    """``(k, w, rho)`` of the two-scale mixture on these fruits (module docstring): for each
    weight ``w`` on a grid, ``k`` (the core's factor) and ``rho`` (the gross component's ratio)
    are set, alternately, so that the 50 % and the ``level`` regions cover exactly their
    finite-sample targets ``ceil((n + 1) q) / n``; among the weights that reach both, the one
    of greatest likelihood. Falls back to a Gaussian (``w = 0``) whose ``level`` coverage is
    exact when no weight does (e.g. no gross misses in the group)."""
    n = len(r)
    t50 = min(math.ceil((n + 1) * 0.5) / n, 1.0)
    tq = min(math.ceil((n + 1) * level) / n, 1.0)
    j50, jq = max(math.ceil(t50 * n) - 1, 0), max(math.ceil(tq * n) - 1, 0)
    # S(k) = k^2 D + V, D = diag(s1^2): whitened by D^-1/2, S = D^1/2 (k^2 I + W) D^1/2 and
    # W = U diag(lam) U^T once, so m2(k) = sum_j e_j^2 / (k^2 + lam_j), e = U^T D^-1/2 d
    W = V / (s1[:, :, None] * s1[:, None, :])
    lam, U = np.linalg.eigh(0.5 * (W + np.swapaxes(W, 1, 2)))
    lam = np.maximum(lam, 0.0)
    e2 = np.einsum("nab,na->nb", U, (r - bias) / s1) ** 2
    logdet_d = 2.0 * np.sum(np.log(s1), axis=1)

    def m2_of(k: float) -> tuple[np.ndarray, np.ndarray]:
        return np.sum(e2 / (k * k + lam), axis=1), logdet_d + np.sum(np.log(k * k + lam), axis=1)

    def k_for(r2: float, j: int) -> float:
        """Least k whose (j + 1)-th smallest m2 is within r2 (coverage >= target)."""
        lo, hi = 1e-3, 1.0
        while np.sort(m2_of(hi)[0])[j] > r2 and hi < 1e4:
            hi *= 2.0
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if np.sort(m2_of(mid)[0])[j] > r2 else (lo, mid)
        return hi

    def rho_for(m: float, w: float) -> float | None:
        """Least rho whose ``level`` radius reaches m, i.e. ``G(m) <= level`` (closed form);
        None if no rho can (the core alone holds more than ``level`` within m)."""
        f = stats.chi2.cdf(m, 3)
        need = (level - (1.0 - w) * f) / w  # F(m / rho^2) must not exceed this
        if need >= f:
            return 1.0
        if need <= 1e-12:
            return None
        rho = math.sqrt(m / stats.chi2.ppf(need, 3))
        return rho if rho <= _MAX_RATIO else None

    best, best_ll = None, -math.inf
    for w in _MIX_WEIGHTS:
        rho, k = 1.0, 1.0
        for _ in range(30):
            k_new = k_for(radius2(0.5, math.inf, w, rho), j50)
            m2 = np.sort(m2_of(k_new)[0])
            rho_new = rho_for(float(m2[jq]), w)
            if rho_new is None:
                break
            done = abs(k_new - k) < 1e-6 * k and abs(rho_new - rho) < 1e-6 * rho
            k, rho = k_new, rho_new
            if done:
                break
        if rho_new is None:
            continue
        m2, logdet = m2_of(k)
        c50 = np.mean(m2 <= radius2(0.5, math.inf, w, rho))
        cq = np.mean(m2 <= radius2(level, math.inf, w, rho) * (1 + 1e-9))
        if abs(c50 - t50) > 1.5 / n or cq < tq - 1e-9:
            continue  # the alternation did not settle on both targets
        ll = _mixture_loglik(m2, logdet, w, rho)
        if ll > best_ll:
            best, best_ll = (float(k), float(w), float(rho)), ll
    if best is None:
        k = k_for(radius2(level), jq)
        return float(k), 0.0, 1.0
    return best
