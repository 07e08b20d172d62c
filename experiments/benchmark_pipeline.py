"""Benchmark: one measurement through the pipeline (I/O excluded), grids 50 and 100.

Targets (this 2-core machine): <= 0.5 s at grid 50 and <= 2 s at grid 100. The peer,
measured in the same run on the same measurements, is the same pipeline with pycpd (the NumPy CPD
reference, 30 iterations, no normalization as pycpd does it) as the registration stage; it runs at
grid 50 only (at 100 it takes minutes). Medians over measurements after a warm-up (compile times
reported apart), stage by stage.

    .venv/bin/python experiments/benchmark_pipeline.py [--data DIR] [--n 6] [--grids 50 100]

``--accuracy`` instead asks whether grid 100 is worth it: every measurement of the dataset
through the pipeline at grid 50, at grid 100, and at grid 100 with the coarse-to-fine
registration (``cpd.coarse_stride`` / ``cpd.coarse_iter``: the first ``--coarse-iter``
iterations on every ``--stride``-th point, about grid-50 density at stride 4),
both methods; prints the cutting-point error against the twin's truth (paired differences to
grid 50) and the time per measurement, all in the same run.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def _dataset(path: str | None):
    from pepperjax import io
    from pepperjax.sim import scenes

    if path is None:
        path = Path(tempfile.gettempdir()) / "pepperjax-bench-at"
        if not (path / "manifest.jsonl").exists():
            scenes.angle_test(
                path, seed=3, n_fruits=2, angles_deg=(-15.0, 0.0, 15.0), progress=False
            )
    return io.open_dataset(path)


def _pycpd_estimate(m, cfg, method: str) -> tuple[float, dict]:
    """Stages 1-5 of pepperjax, then pycpd for the registration; returns (seconds, timings)."""
    from pycpd import AffineRegistration, RigidRegistration

    from pepperjax import pipeline

    t0 = time.perf_counter()
    prep = pipeline.prepare(m, cfg, method)
    X = prep.X[prep.x_mask].astype(np.float64)
    Y, y_mask = cfg.model.grid(cfg.grid)
    Y = np.asarray(Y, np.float64)[np.asarray(y_mask)]
    t1 = time.perf_counter()
    cls = RigidRegistration if method == "rigid" else AffineRegistration
    reg = cls(X=X, Y=Y, w=cfg.cpd.w, max_iterations=cfg.cpd.max_iter, tolerance=cfg.cpd.tol)
    reg.register()
    t2 = time.perf_counter()
    return t2 - t0, {"stages_1_5": t1 - t0, "cpd": t2 - t1}


def _accuracy(a) -> None:
    """Grid 50 vs grid 100 (exact and coarse-to-fine) on the same measurements."""
    import dataclasses
    import os

    from pepperjax import pipeline
    from pepperjax.evaluation import estimate_dataset

    ds = _dataset(a.data)
    ids = list(ds.ids)[: a.n] if a.n else list(ds.ids)
    c2f = pipeline.CPDParams(coarse_stride=a.stride, coarse_iter=a.coarse_iter)
    cases = [("grid 50", pipeline.PipelineConfig(grid=50)),
             ("grid 100", pipeline.PipelineConfig(grid=100)),
             (f"grid 100 c2f s{a.stride} k{a.coarse_iter}",
              dataclasses.replace(pipeline.PipelineConfig(grid=100), cpd=c2f))]
    out = {}
    for name, cfg in cases:
        estimate_dataset(ds, cfg, methods=["rigid", "affine"], ids=ids[:1])  # compile
        t0, c0 = time.perf_counter(), time.process_time()
        run = estimate_dataset(ds, cfg, methods=["rigid", "affine"], ids=ids)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        out[name] = (run.rows, wall / len(ids), cpu / len(ids))
        print(f"# {name}: {wall / len(ids):.2f} s wall, {cpu / len(ids):.2f} s CPU per "
              f"measurement (both methods), load {os.getloadavg()[0]:.1f}", flush=True)
    ref = out["grid 50"][0].set_index(["measurement_id", "method"])
    where = a.data or "the built-in benchmark set"
    print(f"\n{len(ids)} measurements of {where}; "
          "cutting-point error total_mm against the twin's truth\n")
    print("| case | method | fitted | mean mm | median mm | p90 mm | paired - grid 50 (mean +- se) "
          "| s / meas (wall, CPU, both methods) |")
    print("|---|---|---|---|---|---|---|---|")
    for name, (rows, wall, cpu) in out.items():
        r = rows.set_index(["measurement_id", "method"])
        for method in ("rigid", "affine"):
            e = r.xs(method, level="method")["total_mm"].astype(float)
            e0 = ref.xs(method, level="method")["total_mm"].astype(float)
            d = (e - e0.reindex(e.index)).dropna()
            ok = e.dropna()
            se = d.std(ddof=1) / np.sqrt(len(d)) if len(d) > 1 else float("nan")
            print(f"| {name} | {method} | {len(ok)}/{len(e)} | {ok.mean():.2f} | "
                  f"{ok.median():.2f} | {ok.quantile(0.9):.2f} | {d.mean():+.2f} +- {se:.2f} | "
                  f"{wall:.2f}, {cpu:.2f} |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", default=None)
    p.add_argument("--n", type=int, default=6, help="measurements timed per case")
    p.add_argument("--grids", type=int, nargs="+", default=[50, 100])
    p.add_argument("--no-pycpd", action="store_true")
    p.add_argument("--accuracy", action="store_true", help="grid 50 vs 100: errors, time")
    p.add_argument("--stride", type=int, default=4, help="coarse-to-fine stride (--accuracy)")
    p.add_argument("--coarse-iter", type=int, default=20, help="coarse iterations (--accuracy)")
    a = p.parse_args()
    if a.accuracy:
        _accuracy(a)
        return

    import jax

    from pepperjax import pipeline

    ds = _dataset(a.data)
    ms = [ds.get(i) for i in ds.ids[: a.n + 1]]
    print(
        f"{len(ms)} measurements from {ds.path if hasattr(ds, 'path') else a.data}; "
        f"JAX {jax.__version__} on {jax.devices()[0].platform}, {jax.device_count()} device(s)"
    )
    rows = []
    for grid in a.grids:
        for method in ("rigid", "affine"):
            cfg = pipeline.PipelineConfig(grid=grid)
            t0 = time.perf_counter()
            pipeline.estimate(ms[0], cfg, method)  # warm-up: compiles
            compile_s = time.perf_counter() - t0
            per, stages = [], {}
            for m in ms[1:]:
                t0 = time.perf_counter()
                est = pipeline.estimate(m, cfg, method)
                per.append(time.perf_counter() - t0)
                for k, v in est.timings_s.items():
                    stages.setdefault(k, []).append(v)
            peer = None
            if grid == 50 and not a.no_pycpd:
                peer = float(np.median([_pycpd_estimate(m, cfg, method)[0] for m in ms[1:3]]))
            rows.append(
                (
                    grid,
                    method,
                    float(np.median(per)),
                    compile_s,
                    peer,
                    {k: float(np.median(v)) for k, v in stages.items()},
                )
            )
    print(
        "\n| grid | method | ours s/meas | first call (compile) s | pycpd pipeline s | "
        "ours/pycpd | target | stages (median s) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for grid, method, t, c, peer, st in rows:
        target = 0.5 if grid == 50 else 2.0
        ratio = f"{t / peer:.3f} ({peer / t:.0f}x)" if peer else "-"
        stages = ", ".join(f"{k} {v:.3f}" for k, v in st.items())
        print(
            f"| {grid} | {method} | {t:.3f} | {c:.1f} | {peer if peer else '-':} | {ratio} | "
            f"<= {target} s {'ok' if t <= target else 'MISSED'} | {stages} |"
        )


if __name__ == "__main__":
    main()
