"""Error budget of the angle test: each error source on alone, and each off with the rest on.

Two kinds of sources (:mod:`pepperjax.sim.profiles`):

* the rigid motions of the fruit (platform, servos, mounting, range bias) and the evaluation's
  rules (nominal truth, the code's cutting-point definition) are applied to the per-estimate
  signed errors of one simulation (:func:`pepperjax.rigfit.apply_motion`): exact up to how the
  slices cut the moved fruit, and free;
* the others (LIDAR effects, extrinsics, scan window, shapes) change what the sensor sees: each
  configuration is a small simulated angle test (:func:`simulated_budget`).

Each row of a budget gives, for one configuration, the mean ``|e_x|, |e_y|, |e_z|``, total error
and the Table 3-3 shares (total under 25/20/15 mm) per method. :func:`shares` turns the
"on alone" rows into each source's share of the increase over the baseline.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from . import rigfit

__all__ = [
    "POSTHOC_SOURCES",
    "SIM_SOURCES",
    "budget_figure",
    "posthoc_budget",
    "shares",
    "simulated_budget",
    "summarize",
]

#: Post-hoc sources: name -> the rigfit parameters they set (``"stem_code"``: the code's
#: cutting point definition; the nominal truth is always used, it is exact without motions).
POSTHOC_SOURCES: dict[str, tuple[str, ...]] = {
    "platform mounting": ("platform_rot_deg", "platform_offset_mm"),
    "servo offsets": ("servo_bias_deg", "servo_sd_deg"),
    "fruit mounting": ("mount_tilt_sd_deg", "mount_shift_mm", "mount_shift_sd_mm"),
    "range bias": ("range_bias_mm", "range_bias_fruit_sd_mm"),
    "stem definition (code)": ("stem_code",),
}

#: Simulated sources: name -> the RigProfile fields they set.
SIM_SOURCES: dict[str, tuple[str, ...]] = {
    "beam noise 5 mm": ("beam_noise_mm",),
    "incidence bias + dropout": ("incidence_bias_mm", "dropout_cos"),
    "mixed pixels": ("mixed_pixel_prob",),
    "slice-to-slice": ("slice_sd_mm",),
    "extrinsics + scan window + row 360": (
        "extrinsics_t_mm",
        "extrinsics_dt_mm",
        "extrinsics_drot_deg",
        "scan_offset_mm",
        "registration_row_px",
        "slider_step_mm",
        "slider_sd_mm",
    ),
    "bell shapes": ("fruit_shapes", "irregular_fraction"),
}


def summarize(rows: pd.DataFrame, limits: Sequence[float] = (25, 20, 15)) -> dict[str, float]:
    """Mean errors and Table 3-3 shares (%) of a results table, per method (``aff_*, rig_*``)."""
    out: dict[str, float] = {}
    for method, pre in (("affine", "aff"), ("rigid", "rig")):
        g = rows[rows["method"] == method]
        if g.empty:
            continue
        for ax in ("ex", "ey", "ez", "total"):
            out[f"{pre}_{ax}_mean"] = float(g[f"{ax}_mm"].mean())
        for lim in limits:
            out[f"{pre}_total_lt{int(lim)}_pct"] = float(100.0 * np.mean(g["total_mm"] < lim))
    return out


def posthoc_budget(
    signed: pd.DataFrame, values: Mapping[str, Any], *, code: bool = True
) -> pd.DataFrame:
    """Budget of the post-hoc sources on a signed table (:func:`pepperjax.rigfit.signed_table`).

    ``values``: the rigid-motion values of the full profile (names of :data:`rigfit.PARAMS`),
    ``code``: whether the full profile uses the code's cutting point. Rows: ``config`` (``none``,
    ``all``, ``only: S``, ``all but: S``) and the :func:`summarize` columns.
    """
    names = list(POSTHOC_SOURCES)

    def run(on: set[str]) -> dict[str, float]:
        v = {k: values[k] for s in on for k in POSTHOC_SOURCES[s] if k in values}
        c = code and "stem definition (code)" in on
        return summarize(rigfit.apply_motion(signed, v, code=c))

    recs = [dict(config="none", **run(set())), dict(config="all", **run(set(names)))]
    for s in names:
        recs.append(dict(config=f"only: {s}", **run({s})))
        recs.append(dict(config=f"all but: {s}", **run(set(names) - {s})))
    return pd.DataFrame(recs)


def simulated_budget(
    full: Any,
    run_config: Callable[[Any], pd.DataFrame],
    sources: Mapping[str, Sequence[str]] = SIM_SOURCES,
) -> pd.DataFrame:
    """Budget of the simulated sources of profile ``full`` (a RigProfile).

    ``run_config(profile) -> results rows`` simulates and estimates a (small) angle test with a
    profile and scores it (the caller chooses size and rules). Every source off is the ideal
    profile with ``full``'s rules; rows as :func:`posthoc_budget`.
    """
    from .sim import profiles

    full = full.without_rigid_motions()
    base = profiles.IDEAL
    recs = []

    def with_fields(prof, src, names):
        return prof.with_values(**{k: getattr(src, k) for k in names})

    recs.append(dict(config="none", **summarize(run_config(base))))
    recs.append(dict(config="all", **summarize(run_config(full))))
    for s, names in sources.items():
        alone = run_config(with_fields(base, full, names))
        recs.append(dict(config=f"only: {s}", **summarize(alone)))
        rest = run_config(with_fields(full, base, names))
        recs.append(dict(config=f"all but: {s}", **summarize(rest)))
    return pd.DataFrame(recs)


def shares(budget: pd.DataFrame, column: str = "aff_total_mean") -> pd.DataFrame:
    """Each source's share of ``column``'s increase from ``none`` to ``all``: ``source,
    alone`` (on alone minus none), ``removed`` (all minus all-but), ``share_pct`` (of the
    removal effects, normalised to 100)."""
    b = budget.set_index("config")[column]
    srcs = [c[len("only: "):] for c in b.index if c.startswith("only: ")]
    recs = []
    for s in srcs:
        recs.append(dict(source=s, alone=float(b[f"only: {s}"] - b["none"]),
                         removed=float(b["all"] - b[f"all but: {s}"])))  # fmt: skip
    out = pd.DataFrame(recs)
    pos = out["removed"].clip(lower=0.0)
    out["share_pct"] = 100.0 * pos / pos.sum() if pos.sum() > 0 else np.nan
    return out


def budget_figure(shares: pd.DataFrame, path: str | Path) -> Path:
    """Horizontal bars of each source's effect on the mean total error when it is removed from
    the full profile (``shares`` rows ``source, method, removed``), one bar per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 0.35 * len(shares) + 1.5))
    piv = shares.pivot(index="source", columns="method", values="removed")
    piv.plot.barh(ax=ax)
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel("mean total error removed by turning the source off [mm]")
    ax.set_title("Error budget: the full profile minus each source")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)
