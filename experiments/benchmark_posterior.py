"""Speed of the stem posterior: seconds per fruit and effective samples per second.

``python experiments/benchmark_posterior.py [--fruits 5] [--points 512] [--term CONFIG]
[--backend jax|emcee|both]``

Fruits are noisy, tilted cones a little different from the model, with a few outliers (the
posterior's cost depends on the subsample size ``K``, not on where the cloud came from), each
with a registration a few mm and degrees off. Each method runs once to compile, then on
``--fruits`` fresh fruits; printed: median wall time per fruit (targets: Laplace <= 0.1 s,
emcee <= 5 s at ``Emcee(n_walkers=24, n_steps=1000, burn=300)``), emcee's effective sample size
of the cutting point per second and, as a peer measured in the same run, the cost of one
vectorized log-probability call (32 walkers) and one CPD registration of the same cloud at 30x30
(when :mod:`pepperjax.cpd` is available), with the ratios. ``--term`` (default the shipped
``configs/posterior/laplace.yaml``; ``none``: no term) adds that config's rigid discrepancy term,
as ``pepperjax estimate`` does, so the timing includes the term's regions and P(capture) draws.
``--backend`` (default ``jax``, the shipped one): the emcee backend(s) timed (``both``: the JAX
scan and the emcee library on the same fruits, same run; see :class:`pepperjax.posterior.Emcee`).
"""

from __future__ import annotations

import argparse
import time
import warnings
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fruits", type=int, default=5)
    ap.add_argument("--points", type=int, default=512)
    default_term = Path(__file__).resolve().parents[1] / "configs" / "posterior" / "laplace.yaml"
    ap.add_argument("--term", default=str(default_term))
    ap.add_argument("--backend", choices=("jax", "emcee", "both"), default="jax")
    args = ap.parse_args(argv)

    from pepperjax.geometry import Transform, rodrigues_to_matrix
    from pepperjax.models import TruncatedCone
    from pepperjax.posterior import Discrepancy, Emcee, Laplace, ModelOptions, stem_posterior
    from pepperjax.posterior._discrepancy import discrepancy_from_config

    term = Discrepancy()
    if args.term != "none" and Path(args.term).exists():
        import yaml

        d = yaml.safe_load(Path(args.term).read_text()).get("discrepancy") or {}
        term = discrepancy_from_config(d.get("rigid", d))
    from pepperjax.posterior._model import batched_log_prob, initial_theta, make_problem

    opts = ModelOptions(n_points=args.points)
    rng = np.random.default_rng(42)
    cases = []
    for _ in range(args.fruits + 1):
        cone = TruncatedCone(*rng.uniform([13, 18, 75], [18, 23, 95]))
        pts, m = cone.grid(30)
        R = np.asarray(rodrigues_to_matrix(rng.normal(0, 0.2, 3)), float)
        t = np.array([400.0, 0.0, 0.0]) + rng.normal(0, 20, 3)
        X = np.asarray(pts, float)[np.asarray(m)] @ R.T + t
        X = X + rng.normal(0, 10 / 3, X.shape)
        X = np.concatenate([X, rng.uniform(X.min(0), X.max(0), (30, 3))])
        R0 = R @ np.asarray(rodrigues_to_matrix(rng.normal(0, 0.03, 3)), float)
        ref = Transform.similarity(np.asarray(R0, np.float32), 1.0, t + rng.normal(0, 3, 3))
        cases.append((X, ref))
    out: dict = {}
    methods = {"laplace": Laplace()}
    backends = ("jax", "emcee") if args.backend == "both" else (args.backend,)
    for b in backends:
        name = "emcee" if b == backends[0] else f"emcee_{b}"
        methods[name] = Emcee(n_walkers=24, n_steps=1000, burn=300, backend=b)

    def timed(method, c, seed=0):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            post = stem_posterior(
                c[0], c[1], method=method, options=opts, discrepancy=term, seed=seed
            )
        return time.perf_counter() - t0, post

    for name, method in methods.items():
        t_first, _ = timed(method, cases[0])
        runs = [timed(method, c, seed=i) for i, c in enumerate(cases[1:])]
        secs = np.array([r[0] for r in runs])
        out[name] = dict(first_s=t_first, median_s=float(np.median(secs)), max_s=float(secs.max()))
        if name.startswith("emcee"):
            ess = np.array([r[1].diagnostics.ess for r in runs])
            out[name]["ess"] = float(np.median(ess))
            out[name]["ess_per_s"] = float(np.median(ess / secs))
            out[name]["acceptance"] = float(np.median([r[1].diagnostics.acceptance for r in runs]))
            out[name]["max_tau"] = float(np.median([np.max(r[1].diagnostics.tau) for r in runs]))

    # peers: one log-prob call over 32 walkers, one CPD fit
    pr = make_problem(cases[1][0], cases[1][1], options=opts)
    th = jnp.tile(initial_theta(pr), (32, 1))
    jax.block_until_ready(batched_log_prob(th, pr))
    t0 = time.perf_counter()
    for _ in range(50):
        jax.block_until_ready(batched_log_prob(th, pr))
    out["log_prob_32_walkers_ms"] = (time.perf_counter() - t0) / 50 * 1e3
    try:
        from pepperjax import cpd
        from pepperjax.models import TruncatedCone

        Y, ym = TruncatedCone().grid(30)
        X = jnp.asarray(cases[1][0][:900], jnp.float32)

        def fit():
            return jax.block_until_ready(cpd.register(X, Y, method="rigid", y_mask=ym))

        fit()
        t0 = time.perf_counter()
        fit()
        out["cpd_rigid_s"] = time.perf_counter() - t0
    except Exception as exc:  # the peer is optional
        out["cpd_rigid_s"] = float("nan")
        print(f"(cpd peer skipped: {exc})")

    lap, mc = out["laplace"], out["emcee"]
    print(f"fruits: {args.fruits}, subsample K = {args.points}, emcee 24 walkers x 1000 steps, "
          f"term: {type(term).__name__} {getattr(term, 'tails', '')}")  # fmt: skip
    print(f"laplace: {lap['median_s']:.2f} s/fruit (max {lap['max_s']:.2f}; first call with "
          f"compile {lap['first_s']:.1f} s)  target <= 0.1 s")  # fmt: skip
    for name in [k for k in out if k.startswith("emcee")]:
        mc = out[name]
        b = methods[name].backend
        print(f"{name} ({b}): {mc['median_s']:.2f} s/fruit (max {mc['max_s']:.2f}; first "
              f"{mc['first_s']:.1f} s)  target <= 5 s; ESS {mc['ess']:.0f}, {mc['ess_per_s']:.0f} "
              f"effective samples/s, acceptance {mc['acceptance']:.2f}, max tau "
              f"{mc['max_tau']:.0f} steps")  # fmt: skip
    mc = out["emcee"]
    print(f"peer: one log-prob call (32 walkers) {out['log_prob_32_walkers_ms']:.2f} ms; "
          f"one rigid CPD fit {out['cpd_rigid_s']:.2f} s")
    if np.isfinite(out["cpd_rigid_s"]):
        print(f"ratios: laplace / CPD = {lap['median_s'] / out['cpd_rigid_s']:.2f}, "
              f"emcee / CPD = {mc['median_s'] / out['cpd_rigid_s']:.1f}")
        if "emcee_emcee" in out:
            lib = out["emcee_emcee"]["median_s"]
            print(f"emcee library / JAX scan = {lib / mc['median_s']:.2f}")
    return out


if __name__ == "__main__":
    main()
