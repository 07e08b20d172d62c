"""MCMC of the stem posterior with emcee's affine-invariant ensemble sampler.

Two backends run the same Markov chain (Goodman & Weare's stretch move, ``a = 2``, on a red-blue
split of the ensemble shuffled at every step, as emcee's default ``StretchMove``):

* ``"jax"`` (the default): the whole chain is one jit-compiled ``lax.scan`` (compiled once per
  ``(n_walkers, n_steps, K, D)``), so a step costs two vmapped log-probability evaluations and no
  Python round trip;
* ``"emcee"``: the library's ``EnsembleSampler(vectorize=True)``, one Python call of the
  jit-compiled, vmapped log-probability per half-step (the reference implementation).

They use different random streams, so their draws differ but their distribution does not
(``tests/test_posterior.py`` compares them). Diagnostics (emcee's integrated autocorrelation
time, the effective sample size) are computed the same way for both.
"""

from __future__ import annotations

import functools
import warnings
from typing import NamedTuple

import emcee
import jax
import jax.numpy as jnp
import numpy as np

from ._laplace import _invert_hessian, _laplace_core, find_map
from ._model import (
    ModelOptions,
    StemProblem,
    batched_log_prob,
    cutting_point_of,
    fruit_axis_of,
    initial_theta,
    log_prob,
)
from ._result import PosteriorStatus

__all__ = ["ChainTooShortWarning"]


class ChainTooShortWarning(UserWarning):
    """The kept chain is shorter than ``min_tau_multiple`` integrated autocorrelation times."""


_cp_batch = jax.jit(jax.vmap(cutting_point_of, in_axes=(0, None)))
_axis_batch = jax.jit(jax.vmap(fruit_axis_of, in_axes=(0, None)))


@functools.partial(jax.jit, static_argnames=("n_steps",))
def _stretch_chain(key, p0, lp0, problem: StemProblem, n_steps: int, a: float = 2.0):
    """``n_steps`` stretch moves of the ensemble ``p0`` (W, D) with log densities ``lp0`` (W,).

    emcee's ``StretchMove`` (``RedBlueMove(nsplits=2, randomize_split=True)``): each step the
    walkers are shuffled into two halves; each half in turn (the second seeing the first's update)
    proposes ``q = c - z (c - s)`` with ``c`` a uniformly drawn walker of the other half and
    ``z ~ g(z) prop. 1 / sqrt(z)`` on ``[1/a, a]``, accepted with probability
    ``min(1, z^(D-1) p(q) / p(s))``. A NaN density counts as zero. Returns the chain
    (n_steps, W, D) and the acceptances (n_steps, W).
    """
    W, D = p0.shape
    h = W // 2
    lp_fn = jax.vmap(log_prob, in_axes=(0, None))

    def half(carry, S, C, k):
        coords, lp = carry
        ku, kr, ka = jax.random.split(k, 3)
        s, c = coords[S], coords[C]
        z = ((a - 1.0) * jax.random.uniform(ku, (h,), coords.dtype) + 1.0) ** 2 / a
        cr = c[jax.random.randint(kr, (h,), 0, h)]
        q = cr - (cr - s) * z[:, None]
        lq = lp_fn(q, problem)
        lq = jnp.where(jnp.isnan(lq), -jnp.inf, lq)
        log_u = jnp.log(jax.random.uniform(ka, (h,), lp.dtype))
        acc = log_u < (D - 1.0) * jnp.log(z).astype(lp.dtype) + lq - lp[S]
        coords = coords.at[S].set(jnp.where(acc[:, None], q, s))
        lp = lp.at[S].set(jnp.where(acc, lq, lp[S]))
        return (coords, lp), acc

    def step(carry, k):
        kp, k1, k2 = jax.random.split(k, 3)
        perm = jax.random.permutation(kp, W)
        A, B = perm[:h], perm[h:]
        carry, acc_a = half(carry, A, B, k1)
        carry, acc_b = half(carry, B, A, k2)
        acc = jnp.zeros(W, bool).at[A].set(acc_a).at[B].set(acc_b)
        return carry, (carry[0], acc)

    _, (chain, acc) = jax.lax.scan(step, (p0, lp0), jax.random.split(key, n_steps))
    return chain, acc


def _init_scales(options: ModelOptions) -> np.ndarray:
    """Spread of the initial ball around the reference, per parameter (rad, mm, log)."""
    if options.translation_only:
        return np.ones(3)
    s = [0.01] * 3 + [1.0] * 3 + ([0.02] * 3 if options.shape else [0.02])
    if options.infer_sigma:
        s.append(0.05)
    if options.infer_delta:
        s.append(0.3)
    return np.asarray(s)


class Chain(NamedTuple):
    """Kept draws of one run and its diagnostics."""

    theta: np.ndarray  # (S, D)
    cp: np.ndarray  # (S, 3)
    axis_mean: np.ndarray  # (3,)
    centre: np.ndarray  # (D,) the MAP (init "map") or the reference
    map_steps: int
    acceptance: float
    tau: np.ndarray
    ess: float
    status: PosteriorStatus


def run_chain(
    problem: StemProblem,
    *,
    n_walkers: int,
    n_steps: int,
    burn: int,
    thin: int,
    init: str,
    min_tau_multiple: float,
    seed: int,
    backend: str = "jax",
) -> Chain:
    """The stretch-move ensemble sampler on one problem (``backend``: see the module docstring
    and :class:`pepperjax.posterior.Emcee`)."""
    n_dim = problem.options.n_params
    rng = np.random.default_rng(seed)
    scales = _init_scales(problem.options)
    map_steps = 0
    if init == "map":
        centre, _, map_steps = find_map(problem)
        H = np.asarray(_laplace_core(jnp.asarray(centre), problem)[0], float)
        cov, pd = _invert_hessian(H)
        if pd:
            scales = np.minimum(scales, np.sqrt(np.diag(cov)))
    else:
        centre = np.asarray(initial_theta(problem), float)
    dtype = problem.t0.dtype

    def log_prob_fn(thetas: np.ndarray) -> np.ndarray:
        return np.asarray(batched_log_prob(jnp.asarray(thetas, dtype), problem), np.float64)

    p0 = centre + scales * rng.standard_normal((n_walkers, n_dim))
    lp0 = log_prob_fn(p0)
    for _ in range(20):  # redraw walkers that started where the density vanishes
        bad = ~np.isfinite(lp0)
        if not bad.any():
            break
        p0[bad] = centre + 0.1 * scales * rng.standard_normal((int(bad.sum()), n_dim))
        lp0 = log_prob_fn(p0)
    if backend == "jax":
        key = jax.random.key(int(seed) % 2**32)
        full, accepted = _stretch_chain(
            key, jnp.asarray(p0, dtype), jnp.asarray(lp0, dtype), problem, int(n_steps)
        )
        chain = np.asarray(full, np.float64)[burn + thin - 1 :: thin]  # (S, W, D), as get_chain
        acceptance = float(np.mean(np.asarray(accepted)))
    else:
        sampler = emcee.EnsembleSampler(n_walkers, n_dim, log_prob_fn, vectorize=True)
        sampler.random_state = np.random.RandomState(seed).get_state()
        sampler.run_mcmc(p0, n_steps, progress=False)
        chain = sampler.get_chain(discard=burn, thin=thin)  # (S, W, D)
        acceptance = float(np.mean(sampler.acceptance_fraction))
    n_kept = chain.shape[0]
    flat = chain.reshape(-1, n_dim)
    cp = np.asarray(_cp_batch(jnp.asarray(flat, dtype), problem), float)
    axes = np.asarray(_axis_batch(jnp.asarray(flat, dtype), problem), float)
    tau = emcee.autocorr.integrated_time(chain, tol=0, quiet=True) * thin
    tau_cp = emcee.autocorr.integrated_time(cp.reshape(n_kept, n_walkers, 3), tol=0, quiet=True)
    ess = float(n_kept * n_walkers / np.max(tau_cp))
    status = PosteriorStatus.OK
    if not np.all(np.isfinite(cp)):
        status = PosteriorStatus.NON_FINITE_DRAWS
    elif (n_steps - burn) < min_tau_multiple * float(np.max(tau)):
        status = PosteriorStatus.SHORT_CHAIN
        warnings.warn(
            f"emcee: kept {n_steps - burn} steps < {min_tau_multiple:g} x max tau "
            f"({float(np.max(tau)):.0f} steps); run a longer chain",
            ChainTooShortWarning,
            stacklevel=3,
        )
    axis_mean = axes.mean(axis=0)
    axis_mean /= np.linalg.norm(axis_mean)
    return Chain(
        flat,
        cp,
        axis_mean,
        np.asarray(centre, float),
        int(map_steps),
        acceptance,
        np.asarray(tau, float),
        ess,
        status,
    )
