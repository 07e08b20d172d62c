"""Registration time per measurement: the half cone (rigid, affine CPD) against the superellipsoid
(rigid CPD of its prior-mean shape + the shape-and-pose fit), measured in one run on the same
prepared measurements, interleaved, compile excluded (one warm-up call of each first).

    .venv/bin/python experiments/benchmark_shapes.py [seed] [n_fruits] [n_measurements] \
        [dataset] [override ...]

``dataset`` (default ``angle_test``) and further config overrides (e.g.
``dataset.type_weights=[1,1,0,0]``) select the set as ``pepperjax estimate`` reads it; each
model's pipeline settings are the app's (``pepperjax estimate model=cone|superellipsoid``, the
shipped ``configs/model/*.yaml``).

Prints the pipeline's own stage timings (wall, compilation excluded): registration (CPD + shape
fit + stem) and the whole measurement, medians per model and their ratios against the cone
(rigid CPD), and the mean per measurement (the superellipsoid's cluster choice runs only in
scenes with several clusters, which a median hides).
"""

from __future__ import annotations

import sys

import numpy as np

from pepperjax import pipeline
from pepperjax.config import compose, configured_dataset, pipeline_config, to_plain


def main(seed: int = 5, n_fruits: int = 3, n_meas: int = 30, dataset: str = "angle_test",
         *overrides: str) -> None:
    # what `pepperjax estimate dataset=D rig=ideal dataset.seed=S dataset.n_fruits=N ...` reads
    ds = configured_dataset([f"dataset={dataset}", "rig=ideal", f"dataset.seed={seed}",
                             f"dataset.n_fruits={n_fruits}", *overrides])  # fmt: skip
    ids = list(ds.ids)[:: max(1, len(ds.ids) // n_meas)][:n_meas]
    cases = {
        "cone rigid": ("cone", "rigid"),
        "cone affine": ("cone", "affine"),
        "superellipsoid (rigid CPD + fit)": ("superellipsoid", "rigid"),
    }
    ms = [ds.get(i) for i in ids]
    cfgs = {  # the app's pipeline settings for each model (configs/model/<name>.yaml)
        k: pipeline_config(to_plain(compose("estimate", [f"model={model}", "rig=ideal",
                                                         f"cpd.method={method}"])))
        for k, (model, method) in cases.items()
    }  # fmt: skip
    for cfg in cfgs.values():  # warm-up: compile every program once
        pipeline.estimate(ms[0], cfg)
    reg: dict[str, list[float]] = {k: [] for k in cases}
    total: dict[str, list[float]] = {k: [] for k in cases}
    for m in ms:
        for k, cfg in cfgs.items():  # interleaved: the same machine load for every model
            t = pipeline.estimate(m, cfg).timings_s
            reg[k].append(sum(t.get(s, 0.0) for s in ("cpd", "shape", "stem")))
            total[k].append(sum(v for s, v in t.items() if s != "compile"))
    b_reg, b_tot = np.median(reg["cone rigid"]), np.median(total["cone rigid"])
    extra = " ".join(overrides)
    print(f"{len(ms)} measurements ({dataset} seed {seed} {extra}, rig=ideal, grid 50), "
          "wall medians")
    print("| model | registration [s] | per measurement [s] | registration / cone rigid |"
          " per measurement / cone rigid | mean per measurement [s] | mean / cone rigid |")
    print("|---|---|---|---|---|---|---|")
    m_tot = np.mean(total["cone rigid"])
    for k in cases:
        r, t, mt = np.median(reg[k]), np.median(total[k]), np.mean(total[k])
        print(f"| {k} | {r:.3f} | {t:.3f} | {r / b_reg:.2f} | {t / b_tot:.2f} | {mt:.3f} |"
              f" {mt / m_tot:.2f} |")


if __name__ == "__main__":
    args = sys.argv[1:]
    main(*(int(a) for a in args[:3]), *args[3:])
