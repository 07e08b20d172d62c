"""Figures of the evaluation (matplotlib, Agg-safe): Fig. 3-12/3-13/3-14/3-6/3-7/3-17-like.

Each function takes data and a path, writes one PNG and returns the path.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .._status import FITTED
from ._angle_tables import AXES, error_by_inclination

__all__ = [
    "error_heatmaps",
    "error_vs_inclination",
    "fit_view",
    "fit_views",
    "greenhouse_projections",
    "image_projection",
    "text_colour",
]

_AXIS_LABEL = {"ex": "X error", "ey": "Y error", "ez": "Z error", "total": "total error"}


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: str | Path) -> Path:
    """Lay out (unless the figure has its own layout engine), write (PNG, 110 dpi), close."""
    import matplotlib.pyplot as plt

    if fig.get_layout_engine() is None:
        fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def text_colour(rgba: Any) -> str:
    """Black or white, whichever reads better on a background colour ``rgba`` (0..1).

    By the WCAG relative luminance ``L`` of the sRGB colour: black text where
    ``(L + 0.05) / 0.05 >= 1.05 / (L + 0.05)`` (its contrast ratio against black is the larger),
    i.e. ``L > 0.179``; white otherwise.
    """
    c = np.clip(np.asarray(rgba, float)[:3], 0.0, 1.0)
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    lum = float(lin @ np.array([0.2126, 0.7152, 0.0722]))
    return "k" if (lum + 0.05) / 0.05 >= 1.05 / (lum + 0.05) else "w"


def error_heatmaps(rows: pd.DataFrame, path: str | Path, *, methods=("affine", "rigid")) -> Path:
    """Mean error over (alpha, beta) per method (columns) and axis (rows), like Fig. 3-12.

    Each cell is labelled with its value (mm, one decimal) in black or white, whichever reads
    better on the cell's colour (:func:`text_colour`)."""
    plt = _plt()
    r = rows[rows["status"].isin(FITTED)]
    fig, axes = plt.subplots(
        len(AXES), len(methods), figsize=(4.2 * len(methods), 3.4 * len(AXES)), squeeze=False
    )
    vmax = {ax: np.nanmax([r[f"{ax}_mm"].max(), 1.0]) if len(r) else 1.0 for ax in AXES}
    for j, method in enumerate(methods):
        g = r[r["method"] == method]
        for i, ax in enumerate(AXES):
            a = axes[i, j]
            piv = g.pivot_table(
                index="beta_deg", columns="alpha_deg", values=f"{ax}_mm", aggfunc="mean"
            )
            if piv.empty:
                a.set_axis_off()
                continue
            im = a.imshow(
                piv.to_numpy(),
                origin="lower",
                cmap="viridis",
                vmin=0,
                vmax=min(vmax[ax], 60.0),
                aspect="auto",
            )
            a.set_xticks(range(len(piv.columns)), [f"{v:g}" for v in piv.columns])
            a.set_yticks(range(len(piv.index)), [f"{v:g}" for v in piv.index])
            for (yy, xx), v in np.ndenumerate(piv.to_numpy()):
                if np.isfinite(v):
                    a.text(xx, yy, f"{v:.1f}", ha="center", va="center", fontsize=7,
                           color=text_colour(im.cmap(im.norm(v))))
            a.set_title(f"{method}: mean {_AXIS_LABEL[ax]} [mm]", fontsize=9)
            a.set_xlabel("rotation alpha [deg]")
            a.set_ylabel("rotation beta [deg]")
            fig.colorbar(im, ax=a, fraction=0.046)
    return _save(fig, path)


def error_vs_inclination(rows: pd.DataFrame, path: str | Path, *, rule: str = "ring") -> Path:
    """Mean error (+- std) against inclination per method and axis, like Fig. 3-13/3-14."""
    plt = _plt()
    t = error_by_inclination(rows, rule=rule)
    fig, axes = plt.subplots(1, len(AXES), figsize=(4 * len(AXES), 3.2), squeeze=False)
    for i, ax in enumerate(AXES):
        a = axes[0, i]
        for method, g in t.groupby("method"):
            a.errorbar(
                g["inclination_deg"],
                g[f"{ax}_mm_mean"],
                yerr=g[f"{ax}_mm_std"],
                marker="o",
                capsize=3,
                label=method,
            )
        a.set_xlabel(f"inclination [deg] ({rule})")
        a.set_ylabel(f"{_AXIS_LABEL[ax]} [mm]")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    return _save(fig, path)


def fit_view(
    points: np.ndarray,
    fitted_model: np.ndarray,
    path: str | Path,
    *,
    cutting_point: np.ndarray | None = None,
    truth: np.ndarray | None = None,
    title: str = "",
) -> Path:
    """The cluster points with the fitted model surface, front and isometric (Fig. 3-6/3-7).

    Frame M, mm on every axis; one legend for both views, below them (it covers no data).
    """
    plt = _plt()
    fig = plt.figure(figsize=(9, 4.6), layout="constrained")
    a1 = fig.add_subplot(1, 2, 1)
    a1.scatter(points[:, 1], points[:, 2], s=2, c="tab:red", label="LIDAR cluster")
    a1.scatter(
        fitted_model[:, 1], fitted_model[:, 2], s=1, c="tab:blue", alpha=0.3, label="fitted model"
    )
    a2 = fig.add_subplot(1, 2, 2, projection="3d")
    a2.scatter(points[:, 0], points[:, 1], points[:, 2], s=1, c="tab:red")
    a2.scatter(
        fitted_model[:, 0], fitted_model[:, 1], fitted_model[:, 2], s=1, c="tab:blue", alpha=0.2
    )
    for p, c, lab in ((cutting_point, "k", "computed cut"), (truth, "g", "true cut")):
        if p is not None and np.all(np.isfinite(p)):
            a1.scatter([p[1]], [p[2]], marker="x", s=60, c=c, label=lab)
            a2.scatter([p[0]], [p[1]], [p[2]], marker="x", s=60, c=c)
    a1.set_xlabel("y [mm]")
    a1.set_ylabel("z [mm]")
    a1.set_aspect("equal")
    handles, labels = a1.get_legend_handles_labels()
    leg = fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=8,
                     frameon=False)
    for h in leg.legend_handles:  # one readable marker size (the data's are 1..60 pt^2)
        if hasattr(h, "set_sizes"):
            h.set_sizes([30.0])
    a1.set_title(f"front {title}", fontsize=9)
    a2.set_xlabel("x [mm]")
    a2.set_ylabel("y [mm]")
    a2.set_zlabel("z [mm]")
    a2.set_title("isometric", fontsize=9)
    return _save(fig, path)


def image_projection(
    image: np.ndarray,
    path: str | Path,
    *,
    computed_px: dict[str, Any] | None = None,
    truth_px: np.ndarray | None = None,
    bbox: Any = None,
    title: str = "",
) -> Path:
    """The recognition image with projected cutting points and axes (Fig. 3-17-like).

    ``computed_px`` maps a method to ``(cut (2,), axis_line (K, 2))`` pixel coordinates.
    """
    plt = _plt()
    fig, a = plt.subplots(figsize=(6.4, 3.6 * image.shape[0] / image.shape[1] * 640 / 360))
    a.imshow(image)
    colours = {"affine": "tab:orange", "rigid": "tab:cyan"}
    for method, (cut, line) in (computed_px or {}).items():
        c = colours.get(method, "w")
        if line is not None:
            a.plot(line[:, 0], line[:, 1], "-", c=c, lw=1)
        if cut is not None:
            a.plot([cut[0]], [cut[1]], "o", ms=6, c=c, label=f"{method} cut")
    if truth_px is not None:
        a.plot([truth_px[0]], [truth_px[1]], "x", ms=8, c="lime", label="true cut")
    if bbox is not None:
        x0, y0, w, h = bbox
        a.add_patch(plt.Rectangle((x0, y0), w, h, fill=False, ec="w", lw=0.8))
    a.set_axis_off()
    if a.get_legend_handles_labels()[0]:  # beside the image, not on it
        a.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    a.set_title(title, fontsize=9)
    return _save(fig, path)


def fit_views(
    estimates: Any, model: Any, grid: int, out: str | Path, measurements: dict, *, k: int = 2
) -> list[Path]:
    """:func:`fit_view` of the first ``k`` fitted estimates (Fig. 3-6-like), named
    ``fig_3_6_fit_{i}_{method}.png``: cloud, the model grid carried by the fit, cutting points."""
    Y, y_mask = model.grid(int(grid))
    Y = np.asarray(Y)[np.asarray(y_mask)]
    paths: list[Path] = []
    for est in estimates:
        if len(paths) >= k:
            break
        if not est.fitted or est.points is None:
            continue
        fitted = np.asarray(est.result.transform.apply(Y))
        truth = getattr(measurements.get(est.measurement_id), "truth", None)
        paths.append(
            fit_view(
                est.points,
                fitted,
                Path(out) / f"fig_3_6_fit_{len(paths)}_{est.method}.png",
                cutting_point=est.cutting_point,
                truth=None if truth is None else np.asarray(truth.cutting_point_mm),
                title=f"{est.measurement_id} ({est.method})",
            )
        )
    return paths


def greenhouse_projections(
    estimates: Any, measurements: dict, out: str | Path, *, per_type: int = 1
) -> list[Path]:
    """:func:`image_projection` of ``per_type`` measurements per occlusion type (Fig. 3-17-like):
    the computed cutting points and fruit axes of each method and the true cut in the image."""
    from ._report import _project

    by_id: dict[str, dict] = {}
    for est in estimates:
        by_id.setdefault(est.measurement_id, {})[est.method] = est
    shown: dict[str, int] = {}
    paths: list[Path] = []
    for mid, ests in by_id.items():
        m = measurements.get(mid)
        if m is None:
            continue
        occ = str((m.metadata or {}).get("occlusion", "?"))
        if shown.get(occ, 0) >= per_type or getattr(m, "image", None) is None:
            continue
        comp = {}
        for method, est in ests.items():
            if est.fitted:
                line = np.stack([est.top_centre - 80 * est.axis, est.cutting_point])
                comp[method] = (_project(est.cutting_point, m)[0], _project(line, m))
        truth_px = None if m.truth is None else _project(m.truth.cutting_point_mm, m)[0]
        paths.append(
            image_projection(
                m.image,
                Path(out) / f"fig_3_17_type_{occ}_{mid}.png",
                computed_px=comp,
                truth_px=truth_px,
                bbox=next(iter(ests.values())).bbox,
                title=f"{mid} (type {occ})",
            )
        )
        shown[occ] = shown.get(occ, 0) + 1
    return paths
