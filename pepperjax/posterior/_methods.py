"""``stem_posterior``: one entry point, the inference method as a strategy object.

Like optimistix's solvers, the method is a small frozen object carrying its own settings:
:class:`Laplace` (MAP by BFGS, Hessian, delta method) or :class:`Emcee` (ensemble MCMC).
"""

from __future__ import annotations

import dataclasses
import functools
import time
from typing import Literal

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import ArrayLike, Float

from .._errors import InputError
from ..geometry import Transform
from ..models import TruncatedCone
from ._discrepancy import Discrepancy, ScaleModel
from ._emcee import run_chain
from ._evidence import FEATURES, FitContext, evidence_features
from ._laplace import _invert_hessian, _laplace_core, find_map
from ._model import ModelOptions, StemPrior, local_frame, make_problem, param_names
from ._result import Diagnostics, PosteriorStatus, StemPosterior, build_posterior

__all__ = ["Emcee", "Laplace", "stem_posterior"]


@dataclasses.dataclass(frozen=True)
class Laplace:
    """Gaussian (Laplace) posterior: MAP of the log posterior by optimistix BFGS from the
    reference pose, covariance = inverse Hessian (``jax.hessian``) carried to the cutting point
    (eq. 3-22..3-24) by the delta method ``J cov J^T``, ``J = jax.jacfwd(cutting_point)``.

    Attributes
    ----------
    max_steps : int
        BFGS step budget.
    """

    max_steps: int = 256

    def __post_init__(self):
        if not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise InputError("max_steps", self.max_steps, "must be an int >= 1")


@dataclasses.dataclass(frozen=True)
class Emcee:
    """Posterior draws by emcee's affine-invariant ensemble sampler (the stretch move).

    Attributes
    ----------
    n_walkers : int
        Ensemble size (even, >= 2 D).
    n_steps, burn, thin : int
        Steps run, discarded at the start, and the thinning of the kept chain.
    init : {"map", "reference"}
        Centre of the initial ball: the MAP reached by BFGS (shortens burn-in) or the reference.
    min_tau_multiple : float
        Warn (:class:`ChainTooShortWarning`, status ``"short_chain"``) when the kept chain is
        shorter than this many integrated autocorrelation times.
    backend : {"jax", "emcee"}
        ``"jax"``: the same move as emcee's default ``StretchMove``, the whole chain one
        jit-compiled ``lax.scan`` (no Python round trip per step; compiled once per ensemble
        size, chain length and subsample size). ``"emcee"``: the library's
        ``EnsembleSampler(vectorize=True)``, one call of the jit-compiled, vmapped
        log-probability per half-step. Same chain, different random streams.
    """

    n_walkers: int = 32
    n_steps: int = 2000
    burn: int = 500
    thin: int = 1
    init: Literal["map", "reference"] = "map"
    min_tau_multiple: float = 10.0
    backend: Literal["jax", "emcee"] = "jax"

    def __post_init__(self):
        if self.backend not in ("jax", "emcee"):
            raise InputError("backend", self.backend, "must be 'jax' or 'emcee'")
        if not isinstance(self.n_walkers, int) or self.n_walkers < 2 or self.n_walkers % 2:
            raise InputError("n_walkers", self.n_walkers, "must be an even int >= 2")
        ok = isinstance(self.n_steps, int) and isinstance(self.burn, int)
        if not ok or not 0 <= self.burn < self.n_steps or self.thin < 1:
            raise InputError(
                "n_steps",
                (self.n_steps, self.burn, self.thin),
                "needs ints with 0 <= burn < n_steps, thin >= 1",
            )
        if self.init not in ("map", "reference"):
            raise InputError("init", self.init, "must be 'map' or 'reference'")


def _check_points(points: Float[ArrayLike, "N 3"]) -> np.ndarray:
    try:
        pts = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as err:
        raise InputError("points", type(points).__name__, "must be an (N, 3) array") from err
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError("points", pts, "must have shape (N, 3)")
    return pts[np.all(np.isfinite(pts), axis=1)]


def _check_reference(reference: Transform | None) -> None:
    if reference is not None and not isinstance(reference, Transform):
        raise InputError(
            "reference",
            type(reference).__name__,
            "must be a pepperjax.geometry.Transform (F -> M) or None",
        )


@functools.lru_cache(maxsize=1)
def _compiled_cutting_point():
    from ..stem import cutting_point

    return eqx.filter_jit(cutting_point)


def _cutting_point(reference, model, delta):
    return _compiled_cutting_point()(reference, model, delta)


def _robot_cutting_point(reference: Transform | None, model: TruncatedCone, delta: float):
    if reference is None:
        return None
    return np.asarray(_cutting_point(reference, model, float(delta)), dtype=float)


def _terms(discrepancy: Discrepancy | ScaleModel, features: np.ndarray):
    """``((bias, std), tails)`` of the term for one fruit's features."""
    if isinstance(discrepancy, ScaleModel):
        x = features[[FEATURES.index(n) for n in discrepancy.features]]
        return discrepancy.terms(x), discrepancy.tails_of(x)
    if isinstance(discrepancy, Discrepancy):
        return discrepancy.terms(), discrepancy.tails_of()
    raise InputError(
        "discrepancy", type(discrepancy).__name__, "must be a Discrepancy or a ScaleModel"
    )


def stem_posterior(
    points: Float[ArrayLike, "N 3"],
    reference: Transform | None = None,
    *,
    method: Laplace | Emcee = Laplace(),
    model: TruncatedCone | None = None,
    prior: StemPrior = StemPrior(),
    options: ModelOptions = ModelOptions(),
    discrepancy: Discrepancy | ScaleModel = Discrepancy(),
    context: FitContext | None = None,
    point_estimate: Float[ArrayLike, " 3"] | None = None,
    capture_radius: float = 15.0,
    platform=None,
    seed: int = 0,
) -> StemPosterior:
    """Posterior of the stem cutting point of one fruit (frame M, mm).

    The generative model of the scanned points (:mod:`pepperjax.posterior._model`) is fitted
    around ``reference`` by ``method``; the fit's evidence features
    (:func:`pepperjax.posterior._evidence.evidence_features`) set the model-discrepancy term
    (``discrepancy``), which is added to the cutting point (eq. 3-22..3-24) in the fruit's local
    frame; P(capture) is computed around the robot's cutting point.

    Parameters
    ----------
    points : (N, 3)
        The target's cloud in M (mm), e.g. ``PoseEstimate.points``; non-finite rows are dropped.
    reference : Transform or None
        The registration the robot used (model frame F -> M, e.g. ``CPDResult.transform``);
        None: a PCA pose of the cloud with the model's dimensions.
    method : Laplace or Emcee
        The inference strategy and its settings.
    model : TruncatedCone, optional
        The model CPD fitted (default: the thesis's 15/20/80 mm cone).
    prior, options
        :class:`StemPrior`, :class:`ModelOptions`.
    discrepancy : Discrepancy or ScaleModel
        Constant term, or one that grows with the evidence against the fit (default: none).
    context : FitContext, optional
        The pipeline's counts and DBSCAN flags (evidence features).
    point_estimate : (3,), optional
        The robot's cutting point (default: the reference's, eq. 3-22..3-24, else the model's).
    capture_radius : float
        Cutter capture radius (mm) for P(capture).
    platform : Transform or callable, optional
        The map M -> P (a callable on (N, 3) points must be JAX-traceable).
    seed : int
        Seeds the cloud's subsample, the sampler and the P(capture) Monte Carlo.

    Returns
    -------
    StemPosterior
        ``diagnostics.status``: ``"ok"``, ``"map_not_converged"``, ``"hessian_not_pd"``
        (Laplace), ``"short_chain"``, ``"non_finite_draws"`` (emcee).
    """
    t_start = time.perf_counter()
    model = TruncatedCone() if model is None else model
    pts = _check_points(points)
    _check_reference(reference)
    if not isinstance(method, Laplace | Emcee):
        raise InputError("method", type(method).__name__, "must be Laplace() or Emcee(...)")
    if isinstance(method, Emcee) and method.n_walkers < 2 * options.n_params:
        raise InputError(
            "n_walkers", method.n_walkers, f"must be an even int >= 2 * {options.n_params}"
        )
    if point_estimate is not None:
        pe = np.asarray(point_estimate, dtype=float)
        if pe.shape != (3,) or not np.all(np.isfinite(pe)):
            raise InputError("point_estimate", point_estimate, "must be a finite (3,) point in mm")
    else:
        pe = None
    problem = make_problem(pts, reference, model=model, options=options, prior=prior, seed=seed)
    names = tuple(param_names(options))
    if pe is None:
        pe = _robot_cutting_point(reference, model, options.delta)

    if isinstance(method, Laplace):
        theta, ok, steps = find_map(problem, max_steps=method.max_steps)
        H, J, cp, axis = (np.asarray(a, float) for a in _laplace_core(jnp.asarray(theta), problem))
        cov_theta, pd = _invert_hessian(H)
        cp_cov = J @ cov_theta @ J.T
        status = (
            PosteriorStatus.OK
            if ok and pd
            else (PosteriorStatus.MAP_NOT_CONVERGED if not ok else PosteriorStatus.HESSIAN_NOT_PD)
        )
        pe = cp if pe is None else pe
        feats = evidence_features(
            pts, problem, theta, point_estimate=pe, cp=cp, cp_cov=cp_cov, context=context
        )
        term, tails = _terms(discrepancy, feats)
        diag = Diagnostics(
            status=status, map_steps=steps, n_steps=steps, seconds=time.perf_counter() - t_start
        )
        return build_posterior(
            "laplace",
            point_estimate=pe,
            axis_mean=axis,
            local=np.asarray(local_frame(jnp.asarray(axis))),
            discrepancy=term,
            tails=tails,
            features=feats,
            capture_radius=capture_radius,
            platform=platform,
            theta_mean=theta,
            theta_cov=cov_theta,
            param_names=names,
            diagnostics=diag,
            cp_mean=cp,
            cp_cov=cp_cov,
            seed=seed,
        )

    ch = run_chain(
        problem,
        n_walkers=method.n_walkers,
        n_steps=method.n_steps,
        burn=method.burn,
        thin=method.thin,
        init=method.init,
        min_tau_multiple=method.min_tau_multiple,
        seed=seed,
        backend=method.backend,
    )
    cp_mean = ch.cp.mean(axis=0)
    pe = cp_mean if pe is None else pe
    feats = evidence_features(
        pts,
        problem,
        ch.centre,
        point_estimate=pe,
        cp=cp_mean,
        cp_cov=np.cov(ch.cp, rowvar=False),
        context=context,
    )
    term, tails = _terms(discrepancy, feats)
    diag = Diagnostics(
        status=ch.status,
        n_steps=method.n_steps,
        n_walkers=method.n_walkers,
        acceptance=ch.acceptance,
        tau=ch.tau,
        ess=ch.ess,
        seconds=time.perf_counter() - t_start,
        map_steps=ch.map_steps,
    )
    return build_posterior(
        "emcee",
        point_estimate=pe,
        axis_mean=ch.axis_mean,
        local=np.asarray(local_frame(jnp.asarray(ch.axis_mean))),
        discrepancy=term,
        tails=tails,
        features=feats,
        capture_radius=capture_radius,
        platform=platform,
        theta_mean=ch.theta.mean(axis=0),
        theta_cov=np.cov(ch.theta, rowvar=False),
        param_names=names,
        diagnostics=diag,
        cp_samples=ch.cp,
        theta_samples=ch.theta,
        seed=seed,
    )
