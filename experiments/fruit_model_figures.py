"""Figures of the fruit models' fits on the angle test's hardest poses (alpha, beta = +-45 deg):
the cluster points, the half cone (rigid CPD) and the superellipsoid (rigid CPD + shape-and-pose
fit), with the true and estimated cutting points, seen from the sensor (y-z of frame M) and from
the side (x-z).

    .venv/bin/python experiments/fruit_model_figures.py [seed] [n_fruits] [fruit] [out.png]

Writes ``docs/figures/fruit_models_hardest_poses.png`` by default (angle test ``seed`` 5,
``n_fruits`` 3 as in docs/fruit_models.md, fruit index ``fruit`` 0, rig=ideal).
"""

from __future__ import annotations

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from pepperjax import pipeline
from pepperjax.config import compose, configured_dataset, pipeline_config, to_plain

POSES = ((-45, -45), (-45, 45), (45, -45), (45, 45))


def _surface(model, transform, n=40):
    Y, m = model.grid(n)
    Y = np.asarray(Y)[np.asarray(m)]
    return np.asarray(transform.apply(Y)) if hasattr(transform, "apply") else Y


def main(seed: int = 5, n_fruits: int = 3, fruit: int = 0,
         out: str = "docs/figures/fruit_models_hardest_poses.png") -> None:
    # what `pepperjax estimate dataset=angle_test rig=ideal dataset.seed=S dataset.n_fruits=N` reads
    ds = configured_dataset(["dataset=angle_test", "rig=ideal", f"dataset.seed={seed}",
                             f"dataset.n_fruits={n_fruits}"])  # fmt: skip
    ms = {}
    for mid in ds.ids:
        m = ds.get(mid)
        md = dict(m.metadata or {})
        key = (round(float(md["alpha_deg"])), round(float(md["beta_deg"])))
        if key in POSES and int(md.get("fruit_id", -1)) == fruit:
            ms[key] = m
    # the app's settings: `pepperjax estimate model=cone|superellipsoid cpd.method=rigid`
    cone_cfg, se_cfg = (pipeline_config(to_plain(compose("estimate", [
        f"model={name}", "rig=ideal", "cpd.method=rigid"]))) for name in ("cone", "superellipsoid"))
    cone, se = cone_cfg.model, se_cfg.model
    fig, axes = plt.subplots(2, len(POSES), figsize=(4.2 * len(POSES), 8.4))
    for j, key in enumerate(POSES):
        m = ms.get(key)
        if m is None:
            continue
        ec, es = pipeline.estimate(m, cone_cfg), pipeline.estimate(m, se_cfg)
        true = np.asarray(m.truth.cutting_point_mm)
        P = np.asarray(es.points)
        fits = []
        if ec.fitted:
            fits.append(("cone (rigid)", _surface(cone, ec.result.transform), ec,
                         "tab:orange"))
        if es.fitted:
            model, T = se.refine(es.result.transform, es.points)
            fits.append(("superellipsoid (fit)", _surface(model, T), es, "tab:blue"))
        views = ((1, 2, "y (sensor view)"), (0, 2, "x (depth, side view)"))
        for i, (u, v, lab) in enumerate(views):
            ax = axes[i, j]
            ax.scatter(P[:, u], P[:, v], s=2, c="0.6", label=f"cluster ({len(P)} points)")
            for name, S, est, col in fits:
                ax.scatter(S[:, u], S[:, v], s=1, c=col, alpha=0.25)
                e = np.linalg.norm(est.cutting_point - true)
                ax.plot(*est.cutting_point[[u, v]], "x", c=col, ms=10, mew=2,
                        label=f"{name}: {e:.1f} mm")
            ax.plot(*true[[u, v]], "k+", ms=14, mew=2, label="true cutting point")
            ax.set_aspect("equal")
            ax.set_xlabel(f"{lab} [mm]")
            ax.set_ylabel("z [mm]")
            ax.legend(fontsize=7, loc="lower left")
            if i == 0:
                ax.set_title(f"alpha {key[0]:+d}, beta {key[1]:+d} deg")
    fig.suptitle(f"Angle test seed {seed}, fruit {fruit}, rig=ideal: fits on the hardest poses "
                 "(error = 3-D distance in frame M)")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    print("wrote", out)


if __name__ == "__main__":
    a = sys.argv[1:]
    main(*(int(v) for v in a[:3]), *a[3:4])
