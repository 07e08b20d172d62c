# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
# ---

# %% [markdown]
# # Parameter sweeps: DBSCAN eps / minPts, grid size, rigid vs affine
#
# Reads the report of a sweep (`pepperjax sweep -m ...` then `pepperjax report SWEEP_DIR`) and
# plots the trade-offs. Point `PEPPERJAX_SWEEP_DIR` at a finished sweep; without it, this notebook
# runs a small sweep itself on a small simulated angle test (`PEPPERJAX_SWEEP_DATA`, or generated).
#
# A full sweep on the built-in angle test, in parallel (joblib, 2 jobs):
#
#     pepperjax sweep dataset.path=DIR cloud.dbscan.eps=5,10,15 cloud.dbscan.min_pts=5,10,15 \
#         model.grid=50,100 cpd.method=rigid,affine
#     pepperjax report multirun/DATE --metric mean_total_mm

# %%
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use(os.environ.get("MPLBACKEND", "Agg"))
import matplotlib.pyplot as plt

from pepperjax.evaluation import collect_sweep
from pepperjax.sim import scenes


def pepperjax(*args: str) -> None:
    """The ``pepperjax`` command line, as from a shell (the apps run in their own process)."""
    subprocess.run([sys.executable, "-m", "pepperjax_apps.cli", *args], check=True)


sweep_dir = os.environ.get("PEPPERJAX_SWEEP_DIR")
if not sweep_dir:
    data = Path(os.environ.get("PEPPERJAX_SWEEP_DATA") or tempfile.mkdtemp(prefix="pj-sweep-data-"))
    if not (data / "manifest.jsonl").exists():
        scenes.angle_test(
            data, seed=1, n_fruits=1, angles_deg=(0.0, 30.0), n_jobs=1, progress=False
        )
    sweep_dir = tempfile.mkdtemp(prefix="pj-sweep-")
    pepperjax(
        "sweep",
        "hydra/launcher=basic",
        f"dataset.path={data}",
        "cpd.method=rigid,affine",
        "cloud.dbscan.eps=6,10",
        "cloud.dbscan.min_pts=5,15",
        "model.grid=20",
        "progress=false",
        "evaluation.figures=false",
        f"hydra.sweep.dir={sweep_dir}",
    )
pepperjax("report", sweep_dir, "--metric", "mean_total_mm")

# %%
df = collect_sweep(sweep_dir)
df["cloud.dbscan.eps"] = df["cloud.dbscan.eps"].astype(float)
df["cloud.dbscan.min_pts"] = df["cloud.dbscan.min_pts"].astype(int)
print(df[["method", "cloud.dbscan.eps", "cloud.dbscan.min_pts", "mean_total_mm", "n_fitted"]])

# %% [markdown]
# ## Mean total error against eps, one line per minPts, per method

# %%
fig, axes = plt.subplots(1, df["method"].nunique(), figsize=(10, 3.5), squeeze=False)
for ax, (method, g) in zip(axes[0], df.groupby("method"), strict=True):
    for mp, h in g.groupby("cloud.dbscan.min_pts"):
        h = h.sort_values("cloud.dbscan.eps")
        ax.plot(h["cloud.dbscan.eps"], h["mean_total_mm"], "o-", label=f"minPts {mp}")
    ax.set_title(method)
    ax.set_xlabel("DBSCAN eps [mm]")
    ax.set_ylabel("mean total error [mm]")
    ax.legend()
fig.tight_layout()
fig.savefig(Path(sweep_dir) / "tradeoffs.png")
plt.show()

# %% [markdown]
# ## Time against accuracy (grid size is the main lever on CPD time)

# %%
if "mean_t_cpd_s" in df.columns:
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for method, g in df.groupby("method"):
        ax.scatter(g["mean_t_cpd_s"], g["mean_total_mm"], label=method)
    ax.set_xlabel("CPD time per measurement [s]")
    ax.set_ylabel("mean total error [mm]")
    ax.legend()
    plt.show()
