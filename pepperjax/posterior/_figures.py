"""Figures of the stem posterior: the corner plot, the 90 % region on the registration image,
and the reliability diagram of the calibration study."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..io import Measurement
from ..pipeline import PoseEstimate
from ._result import StemPosterior

__all__ = [
    "corner_figure",
    "ellipsoid_pixels",
    "region_figure",
    "reliability_figure",
    "touch_tradeoff_figure",
]

_LEVELS_CURVE = tuple(float(q) for q in np.round(np.arange(0.05, 1.0, 0.05), 2))


def ellipsoid_pixels(
    post: StemPosterior, measurement: Measurement, level: float = 0.9, n: int = 24
) -> np.ndarray:
    """Pixels (column, row) of the ``level`` credible ellipsoid's surface (frame M -> C, eq.
    3-16..3-21), ``(n * n, 2)``; NaN behind the camera."""
    from ..camera import project_points_valid

    e = post.ellipsoid(level)
    u, v = np.meshgrid(np.linspace(0, np.pi, n), np.linspace(0, 2 * np.pi, n), indexing="ij")
    sphere = np.stack([np.sin(u) * np.cos(v), np.sin(u) * np.sin(v), np.cos(u)], -1).reshape(-1, 3)
    pts_M = e.centre + (sphere * e.axes) @ e.rotation.T
    return _to_pixels(pts_M, measurement, project_points_valid)


def _to_pixels(pts_M: np.ndarray, m: Measurement, project) -> np.ndarray:
    R_cl, t_cl = (np.asarray(a, float) for a in m.camera_from_lidar)
    h = float(m.image_height_mm)
    pts_C = (pts_M - np.array([0.0, 0.0, h])) @ R_cl.T + t_cl  # frame M -> C (architecture.md)
    px, ok = project(np.asarray(pts_C, np.float32), m.camera)
    px = np.asarray(px, float)
    px[~np.asarray(ok)] = np.nan
    return px


def region_figure(
    post: StemPosterior, measurement: Measurement, path: Path, estimate: PoseEstimate | None = None
) -> Path:
    """The registration image with the 90 % region's outline, the robot's cutting point and the
    truth (if known)."""
    import matplotlib.pyplot as plt
    from scipy.spatial import ConvexHull

    from ..camera import project_points_valid

    fig, ax = plt.subplots(figsize=(7, 4.2))
    ax.imshow(measurement.image)
    px = ellipsoid_pixels(post, measurement)
    px = px[np.all(np.isfinite(px), axis=1)]
    if len(px) >= 3:
        hull = ConvexHull(px)
        loop = np.append(hull.vertices, hull.vertices[0])
        ax.fill(px[loop, 0], px[loop, 1], color="yellow", alpha=0.35, label="90 % region")
    marks = [(post.point_estimate, "r+", "robot's cutting point")]
    if getattr(measurement, "truth", None) is not None:
        marks.append((np.asarray(measurement.truth.cutting_point_mm, float), "cx", "truth"))
    for p, style, label in marks:
        q = _to_pixels(np.asarray(p, float)[None], measurement, project_points_valid)[0]
        ax.plot(q[0], q[1], style, ms=10, mew=2, label=label)
    if estimate is not None and estimate.points is not None:
        q = _to_pixels(np.asarray(estimate.points, float), measurement, project_points_valid)
        ax.plot(q[:, 0], q[:, 1], ",", color="cyan", alpha=0.5)
    ax.set_title(f"{measurement.id}: P(capture) = {post.p_capture:.2f} ({post.method})")
    ax.legend(loc="lower right", fontsize=7)
    ax.set_axis_off()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def corner_figure(post: StemPosterior, path: Path, seed: int = 0) -> Path:
    """Corner plot of the fruit-pose parameters and the cutting point (mm, frame M). Laplace:
    draws from its Gaussian."""
    import corner
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(seed)
    if post.theta_samples is not None and post.samples is not None:
        theta, cp = post.theta_samples, post.samples
    else:
        theta = rng.multivariate_normal(post.theta_mean, post.theta_cov, 4000)
        cp = rng.multivariate_normal(post.mean, post.cov, 4000)
    names = list(post.param_names)
    keep = [i for i, nm in enumerate(names) if not nm.startswith("om_")]
    data = np.concatenate([theta[:, keep], cp - post.point_estimate], axis=1)
    labels = [names[i] for i in keep] + ["cp_x - est", "cp_y - est", "cp_z - est"]
    fig = corner.corner(data, labels=labels, quantiles=[0.05, 0.5, 0.95], show_titles=False,
                        label_kwargs={"fontsize": 8})  # fmt: skip
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def reliability_figure(ev: pd.DataFrame, path: str | Path, title: str = "") -> Path:
    """Nominal vs empirical coverage, one panel per CPD method, one line per scenario."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    methods = sorted(ev["cpd_method"].unique())
    fig, axes = plt.subplots(1, len(methods), figsize=(5.0 * len(methods), 4.8), squeeze=False)
    qs = np.array(_LEVELS_CURVE)
    for ax, mth in zip(axes[0], methods, strict=True):
        g = ev[ev["cpd_method"] == mth]
        n = len(g)
        band = 1.96 * np.sqrt(qs * (1 - qs) / max(n, 1))
        ax.fill_between(qs, qs - band, qs + band, color="0.88", label=f"95 % band (n={n})")
        ax.plot([0, 1], [0, 1], "k--", lw=1)
        ax.plot(
            qs,
            [g[f"cov_{q:.2f}"].mean() for q in qs],
            "k-",
            marker="o",
            ms=3,
            lw=2,
            label=f"all (n={n})",
        )
        for sc, h in g.groupby("scenario"):
            ax.plot(
                qs,
                [h[f"cov_{q:.2f}"].mean() for q in qs],
                marker=".",
                ms=4,
                lw=1,
                label=f"{sc} (n={len(h)})",
            )
        ax.set_title(f"{mth} CPD" + (f" - {title}" if title else ""))
        ax.set_xlabel("nominal level of the credible ellipsoid")
        ax.set_ylabel("share of held-out fruits whose true cutting point is inside")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def touch_tradeoff_figure(
    curves: pd.DataFrame, points: pd.DataFrame, path: str | Path, title: str = ""
) -> Path:
    """Share of fruits sent to a touch check vs share of misses caught, one panel per CPD
    method, one curve per ranking score (``curves``: ``cpd_method, score, sent, caught``); the
    chosen rules' operating points (``points``: ``cpd_method, rule, sent_to_check,
    misses_caught``) and the target corner (<= 35 % sent, >= 90 % caught)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    methods = sorted(curves["cpd_method"].unique())
    fig, axes = plt.subplots(1, len(methods), figsize=(5.0 * len(methods), 4.6), squeeze=False)
    for ax, mth in zip(axes[0], methods, strict=True):
        ax.fill_between([0, 0.35], [0.9, 0.9], [1.0, 1.0], color="0.85", label="target")
        for sc, g in curves[curves["cpd_method"] == mth].groupby("score"):
            ax.plot(g["sent"], g["caught"], lw=1.5, label=str(sc))
        for r in points[points["cpd_method"] == mth].itertuples():
            ax.plot(r.sent_to_check, r.misses_caught, "o", ms=6, label=f"rule: {r.rule}")
        ax.plot([0, 1], [0, 1], "k:", lw=1)
        ax.set_title(f"{mth} CPD" + (f" - {title}" if title else ""))
        ax.set_xlabel("share of fruits sent to a touch check")
        ax.set_ylabel("share of misses (> capture radius) caught")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1.02)
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
