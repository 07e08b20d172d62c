"""Prototype I's results on the twin: Table 3-1, the greenhouse fits (Fig. 3-6/3-7), DBSCAN timing.

:func:`run` is what ``pepperjax tables scenario=prototype1`` and ``pepperjax prototype1`` call:

1. *Lab test* (§3.2.3). For each rig profile of ``rigs`` a dataset of ``repeats`` Table 3-1
   grids is written once (:func:`pepperjax.sim.prototype1.write_dataset`, cached by its
   settings) or read from ``dataset_path``; every measurement goes through the Prototype I
   pipeline (:func:`pepperjax.prototype1.estimate_dataset`). The thesis took one scan per
   setting ("measurement for 9 different angle configurations was acquired and analyzed"), so
   each repeat is one table like the thesis's, and the mean absolute error per set angle is
   judged table by table: how many tables are within ``tolerance_deg`` of the thesis's at every
   set angle, and the 90 % range of each cell over the tables.
2. *Greenhouse fits* (§3.2.3, Fig. 3-6/3-7): the two-fruit scene, the half truncated cone
   (80 mm, 50/30 mm top/bottom diameters) fitted to each fruit's cluster; our ``R`` and ``T``
   beside the thesis's printed ones and the true pose.
3. *DBSCAN timing* (§3.2.4): one uncropped scan, the same cropped to the harvesting area and a
   random subset of the thesis's cropped size, beside 654.83 s / 4.61 s.

Outputs (in ``out_dir``): ``table_3_1.csv`` (``source, table`` and Table 3-1's columns; the
thesis's rows first), ``lab_rows.csv`` (every scan), ``table_3_1.md``, ``greenhouse.md`` /
``greenhouse_fits.csv``, ``fig_3_6_front.png`` / ``fig_3_7_isometric.png``,
``dbscan_timing.csv`` / ``.md`` and ``summary.json``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from . import prototype1 as p1
from ._errors import InputError

__all__ = [
    "FIT_SPLITS",
    "RigFit",
    "StudySettings",
    "cpd_study",
    "cpd_variants",
    "estimation_bank",
    "fit_rig",
    "fit_study",
    "fitted_rig",
    "lab_dataset",
    "lab_report",
    "lab_rows",
    "run",
    "settings_from_config",
    "settings_from_mapping",
    "with_metadata",
]


@dataclasses.dataclass(frozen=True)
class StudySettings:
    """What the study runs (see the module doc).

    ``seed``: the datasets' seed (the pipeline was developed on seed 0, earlier rigs were
    judged on 1-3; 4 is docs/prototype1.md's evaluation of the fitted ``thesis`` rig);
    ``repeats``: tables per rig (one scan per setting each); ``rigs``: profiles of
    :data:`pepperjax.sim.prototype1.RIGS`; ``registrations``: ``icp`` (the thesis's SVD fit with
    closest-point pairs) and/or ``cpd`` (CPD rigid); ``n_greenhouse``: two-fruit scenes per
    dataset; ``dataset_path``: an existing ``prototype1`` dataset instead of the cached ones;
    ``cache_dir``: where the cached datasets live. ``task``: ``study`` (:func:`run`) or ``fit``
    (:func:`fit_study`: the thesis rig's fit, with ``fit_seed``, ``fit_repeats`` tables per
    level of ``fit_slice_sd_mm``, and the held-out ``fit_splits``, the first the one used;
    ``fit_level_effect``: fit the manipulator error shared per table and set angle too) or
    ``cpd`` (:func:`cpd_study`: ICP and CPD rigid variants on the same lab clusters).
    """

    seed: int = 4
    repeats: int = 12
    rigs: tuple[str, ...] = ("ideal", "thesis")
    registrations: tuple[str, ...] = ("icp",)
    angles_deg: tuple[float, ...] = (90.0, 75.0, 60.0)
    tolerance_deg: float = 2.0
    n_greenhouse: int = 1
    dataset_path: str | None = None
    cache_dir: str = "~/.cache/pepperjax"
    timing: bool = True
    timing_seed: int = 7
    subset_points: int = 6422
    figures: bool = True
    progress: bool = True
    task: str = "study"
    fit_seed: int = 10
    fit_repeats: int = 6
    fit_slice_sd_mm: tuple[float, ...] = (0.0, 1.5, 3.0, 6.0)
    fit_splits: tuple[str, ...] = ("pitch", "roll")
    fit_level_effect: bool = True

    def __post_init__(self):
        from .sim import prototype1 as s1

        if self.task not in ("study", "fit", "cpd"):
            raise InputError("task", self.task, "expected study, fit or cpd")
        for sp in self.fit_splits:
            if sp not in FIT_SPLITS:
                raise InputError("fit_splits", sp, f"expected one of {FIT_SPLITS}")
        if int(self.fit_repeats) < 2:
            raise InputError("fit_repeats", self.fit_repeats, "must be >= 2")
        if any(v < 0 for v in self.fit_slice_sd_mm) or not self.fit_slice_sd_mm:
            raise InputError("fit_slice_sd_mm", self.fit_slice_sd_mm, "expected levels >= 0")

        for r in self.rigs:
            if r not in s1.RIGS:
                raise InputError("rigs", r, f"expected one of {sorted(s1.RIGS)}")
        for r in self.registrations:
            if r not in ("icp", "cpd"):
                raise InputError("registrations", r, "expected icp or cpd")
        if int(self.repeats) < 1:
            raise InputError("repeats", self.repeats, "must be >= 1")
        if not self.rigs or not self.registrations:
            raise InputError("rigs/registrations", self.rigs, "must not be empty")


def settings_from_mapping(values: Mapping[str, Any] | None) -> StudySettings:
    """:class:`StudySettings` from a plain mapping (flat keys, or ``lab`` / ``timing``
    sections as in ``configs/prototype1.yaml``); an unknown key raises
    :class:`~pepperjax.InputError` naming it."""
    d = dict(values or {})
    flat: dict[str, Any] = {}
    if isinstance(d.get("lab"), Mapping):
        flat.update(d.pop("lab"))
    if isinstance(d.get("timing"), Mapping):  # a section; ``timing: false`` is the flat key
        for k, v in d.pop("timing").items():
            flat[{"enabled": "timing", "seed": "timing_seed"}.get(k, k)] = v
    if isinstance(d.get("fit"), Mapping):
        for k, v in d.pop("fit").items():
            flat[f"fit_{k}"] = v
    flat.update(d)
    known = {f.name for f in dataclasses.fields(StudySettings)}
    for k in flat:
        if k not in known:
            raise InputError(k, flat[k], f"unknown key; known: {sorted(known)}")
    for k in ("rigs", "registrations", "fit_splits"):
        if k in flat:
            flat[k] = tuple(str(v) for v in flat[k])
    for k in ("angles_deg", "fit_slice_sd_mm"):
        if k in flat:
            flat[k] = tuple(float(v) for v in flat[k])
    return StudySettings(**flat)


def settings_from_config(cfg: Mapping[str, Any]) -> StudySettings:
    """:class:`StudySettings` of ``pepperjax tables scenario=prototype1`` (a plain mapping of the
    composed config): its ``prototype1`` section, ``dataset.path`` / ``dataset.cache_dir``,
    ``evaluation.figures`` and ``progress``. A wrong value raises
    :class:`~pepperjax.ConfigError` naming the key."""
    from ._errors import ConfigError

    ds = dict(cfg.get("dataset") or {})
    values = dict(cfg.get("prototype1") or {})
    values.setdefault("dataset_path", ds.get("path"))
    if ds.get("cache_dir"):
        values.setdefault("cache_dir", str(ds["cache_dir"]))
    values.setdefault("figures", bool((cfg.get("evaluation") or {}).get("figures", True)))
    values.setdefault("progress", bool(cfg.get("progress", True)))
    try:
        return settings_from_mapping(values)
    except (InputError, TypeError) as exc:
        key = f"prototype1.{getattr(exc, 'field', '')}"
        raise ConfigError(key, getattr(exc, "value", None), getattr(exc, "why", str(exc))) from None


def lab_dataset(rig: str, s: StudySettings, *, log: Callable[[str], Any] = print) -> Path:
    """The cached ``prototype1`` dataset of rig profile ``rig`` (written on first use)."""
    from .sim import prototype1 as s1

    # the profile's values are in the key: a refitted rig of the same name is a new dataset
    from .sim.profiles import scene_values

    values = scene_values(dataclasses.asdict(s1.RIGS[rig]), "prototype1")
    values.pop("sources", None)
    key = json.dumps([rig, s.seed, s.repeats, list(s.angles_deg), s.n_greenhouse, 2, values],
                     sort_keys=True, default=str)  # fmt: skip
    tag = hashlib.sha256(key.encode()).hexdigest()[:10]
    path = Path(s.cache_dir).expanduser() / f"prototype1-{rig}-s{s.seed}-{tag}"
    if not (path / "done.json").exists():
        log(f"writing the prototype1 dataset ({rig}) to {path}")
        summary = s1.write_dataset(path, seed=s.seed, repeats=s.repeats, rig=rig,
                                   angles_deg=s.angles_deg, n_greenhouse=s.n_greenhouse,
                                   progress=s.progress)  # fmt: skip
        (path / "done.json").write_text(json.dumps(summary, default=str))
    return path


_META = ("scenario", "rig", "set_roll_deg", "set_pitch_deg", "repeat", "fruit")


def with_metadata(run: Any) -> pd.DataFrame:
    """The rows of a :class:`~pepperjax.evaluation.DatasetRun` of
    :func:`pepperjax.prototype1.estimate_dataset` with the scenario's metadata columns
    (``scenario, rig, set_roll_deg, set_pitch_deg, repeat, fruit``)."""
    rows = run.rows.copy()
    for key in _META:
        rows[key] = [(getattr(run.measurements.get(i), "metadata", None) or {}).get(key)
                     for i in rows["measurement_id"]]  # fmt: skip
    return rows


def lab_rows(rows: pd.DataFrame) -> pd.DataFrame:
    """Table 3-1 rows (set, calculated, error = set - calculated) of the lab measurements of
    :func:`with_metadata`'s rows."""
    lab = rows[rows["scenario"] == "prototype1_lab"]
    out = [
        p1.lab_row(r.set_roll_deg, r.set_pitch_deg, r.roll_deg, r.pitch_deg, rig=r.rig,
                   repeat=int(r.repeat), status=r.status, registration=r.method,
                   measurement_id=r.measurement_id, err3d_m_mm=r.err3d_m_mm)
        for r in lab.itertuples()
    ]  # fmt: skip
    return pd.DataFrame(out)


def _fmt(x: float) -> str:
    return "" if not np.isfinite(x) else f"{x:.2f}"


def _per_table_mae(rows: pd.DataFrame) -> dict[int, pd.DataFrame]:
    return {int(k): p1.mean_abs_error_per_angle(g) for k, g in rows.groupby("repeat")}


def lab_report(
    by_source: dict[str, pd.DataFrame], tol: float, *, held_out: str | None = None
) -> tuple[str, dict]:
    """Markdown of Table 3-1 beside the thesis's and the per-set-angle mean absolute errors,
    judged table by table (``repeat`` = table), and its summary per source (``n_tables``,
    ``n_tables_within``, ``cells_inside_90``, ``mean_deg``, ``se_deg``, ``expected_within``,
    ``n_cells_expected_within``, ``share_tables_within``, ``share_pairs_within``,
    ``per_table_within``, ``held_out``). ``held_out`` (``pitch`` / ``roll``): also the rows
    with that set angle at 75, the ones the ``thesis`` rig's fit left out: per table their mean
    |error| per axis, beside the thesis's."""
    thesis = p1.thesis_table_3_1()
    ref = p1.mean_abs_error_per_angle(thesis)
    cols = list(ref.columns)
    out = ["## Table 3-1 (deg; error = set - calculated): the thesis and our first table", ""]
    head = ["set roll", "set pitch", "thesis calc roll", "thesis calc pitch", "thesis err roll",
            "thesis err pitch"]  # fmt: skip
    for k in by_source:
        head += [f"{k} calc roll", f"{k} calc pitch", f"{k} err roll", f"{k} err pitch"]
    out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, row in thesis.iterrows():
        cells = [f"{row[c]:g}" if i < 2 else _fmt(row[c]) for i, c in enumerate(thesis.columns)]
        for rows in by_source.values():
            t = rows[rows.repeat == rows.repeat.min()]
            m = t[(t.set_roll_deg == row.set_roll_deg) & (t.set_pitch_deg == row.set_pitch_deg)]
            cells += [_fmt(m[c].iloc[0]) if len(m) else "" for c in p1.TABLE_3_1_COLUMNS[2:]]
        out.append("| " + " | ".join(cells) + " |")
    out += [
        "",
        "## Mean absolute error per set angle (deg)",
        "",
        "Ours: the mean over the tables, the 90 % range of one table (5th-95th percentile "
        "over the tables) and the share of tables within "
        f"{tol:g} deg of the thesis in that cell.",
        "",
        "| source | axis | " + " | ".join(f"{c:g}" for c in cols) + " |",
        "|---|---|" + "---|" * len(cols),
        "| thesis | roll | " + " | ".join(_fmt(ref.loc["roll", c]) for c in cols) + " |",
        "| thesis | pitch | " + " | ".join(_fmt(ref.loc["pitch", c]) for c in cols) + " |",
    ]
    verdict, summary = [], {}
    for name, rows in by_source.items():
        per = _per_table_mae(rows)
        stack = np.stack([per[k].reindex(index=["roll", "pitch"], columns=cols).to_numpy()
                          for k in sorted(per)])  # fmt: skip
        mean, lo, hi = stack.mean(0), *np.quantile(stack, [0.05, 0.95], axis=0)
        within = np.abs(stack - ref.loc[["roll", "pitch"], cols].to_numpy()) <= tol
        for i, axis in enumerate(("roll", "pitch")):
            cells = [f"{mean[i, j]:.2f} ({lo[i, j]:.2f}-{hi[i, j]:.2f}; "
                     f"{within[:, i, j].mean():.0%})" for j in range(len(cols))]  # fmt: skip
            out.append(f"| {name} | {axis} | " + " | ".join(cells) + " |")
        n_pass = int(within.all(axis=(1, 2)).sum())
        refv = ref.loc[["roll", "pitch"], cols].to_numpy()
        inside = int(((lo <= refv) & (refv <= hi)).sum())
        se = (
            stack.std(0, ddof=1) / np.sqrt(len(stack))
            if len(stack) > 1
            else np.full_like(mean, np.nan)
        )
        exp_within = np.abs(mean - refv) <= tol
        T = len(stack)
        pairs = [
            np.all(np.abs(stack[j] - stack[i]) <= tol) for i in range(T) for j in range(T) if i != j
        ]
        ceiling = float(np.mean(pairs)) if pairs else float("nan")
        missed = [
            f"{a} {c:g}"
            for i, a in enumerate(("roll", "pitch"))
            for j, c in enumerate(cols)
            if not exp_within[i, j]
        ]
        verdict.append(
            f"- {name}: expected per-angle MAE (mean over {T} tables, standard error "
            + (f"{se.max():.2f} deg at most" if T > 1 else "none with one table")
            + f") within {tol:g} deg of the thesis's in "
            f"{int(exp_within.sum())} of {exp_within.size} cells"
            + (f" (misses: {', '.join(missed)})" if missed else "")
            + f"; single tables: {n_pass} of {T} tables within {tol:g} deg of the thesis at every "
            f"set angle, roll and pitch ({n_pass / T:.0%}; one of our tables against another of "
            f"the same rig: {ceiling:.0%}); the thesis's value is inside our 90 % range in "
            f"{inside} of {stack.shape[1] * stack.shape[2]} cells."
        )
        summary[name] = {
            "n_tables": T, "n_tables_within": n_pass, "cells_inside_90": inside,
            "mean_deg": {a: dict(zip(cols, mean[i].round(3).tolist(), strict=True))
                         for i, a in enumerate(("roll", "pitch"))},
            "se_deg": {a: dict(zip(cols, se[i].round(3).tolist(), strict=True))
                       for i, a in enumerate(("roll", "pitch"))},
            "expected_within": {a: dict(zip(cols, exp_within[i].tolist(), strict=True))
                                for i, a in enumerate(("roll", "pitch"))},
            "n_cells_expected_within": int(exp_within.sum()),
            "share_tables_within": n_pass / T,
            "share_pairs_within": ceiling,
            "per_table_within": within.all(axis=(1, 2)).tolist(),
        }  # fmt: skip
    if held_out is not None:
        hrows = thesis[thesis[f"set_{held_out}_deg"] == 75.0]
        out += ["", f"### The rows the fit held out (set {held_out} 75): mean |error| over them",
                "", "Ours: mean over the tables (90 % range of one table); the thesis's value's "
                "quantile among our tables.", "",
                "| source | axis | thesis | ours | quantile |",
                "|---|---|---|---|---|"]  # fmt: skip
        for name, rows in by_source.items():
            h = rows[rows[f"set_{held_out}_deg"] == 75.0]
            rec = {}
            if not len(h):  # a grid without the held-out set angle
                out.append(f"| {name} | - | - | no rows with set {held_out} 75 | - |")
                continue
            for a in ("roll", "pitch"):
                per = h[f"err_{a}_deg"].abs().groupby(h["repeat"]).mean().to_numpy()
                th = float(hrows[f"err_{a}_deg"].abs().mean())
                q = float(np.mean(per <= th))
                lo_h, hi_h = np.quantile(per, [0.05, 0.95])
                out.append(f"| {name} | {a} | {th:.2f} | {per.mean():.2f} ({lo_h:.2f}-{hi_h:.2f}) "
                           f"| {q:.2f} |")  # fmt: skip
                rec[a] = {"thesis": th, "mean": float(per.mean()), "lo": float(lo_h),
                          "hi": float(hi_h), "thesis_quantile": q}  # fmt: skip
            summary[name]["held_out"] = rec
    out += ["", "### Within tolerance: the expected MAE per cell, and table by table", "",
            f"Judged two ways: (1) the expected per-angle MAE of one table (our mean over the "
            f"tables) within {tol:g} deg of the thesis's one-table value in each of the six "
            f"(axis, set angle) cells; (2) the share of single tables within {tol:g} deg in all "
            "six cells, beside the share one of our tables reaches against another table of the "
            "same rig (what a rig reaches when the reference table is one draw of that rig).", "",
            *verdict, ""]  # fmt: skip
    return "\n".join(out) + "\n", summary


def _greenhouse(run: Any, rig: str, s: StudySettings, out: Path) -> tuple[str, pd.DataFrame]:
    from .sim import prototype1 as s1

    rows = with_metadata(run)
    rows = rows[rows["scenario"] == "prototype1_greenhouse"]
    recs = []
    for r in rows.itertuples():
        est = next(e for e in run.estimates if e.measurement_id == r.measurement_id)
        m = run.measurements[r.measurement_id]
        fruit = int(m.metadata.get("fruit", 0))
        th = s1.GREENHOUSE_FRUITS[fruit - 1]
        rec = {"rig": rig, "measurement_id": r.measurement_id, "fruit": fruit,
               "status": r.status, "err3d_m_mm": r.err3d_m_mm,
               "true_roll_deg": m.truth.extra["true_roll_deg"],
               "true_pitch_deg": m.truth.extra["true_pitch_deg"]}  # fmt: skip
        rec.update(thesis_roll_deg=th["angles_deg"][0], thesis_pitch_deg=th["angles_deg"][1])
        if est.fitted:
            cr, cp = p1.table_angles(r.roll_deg, r.pitch_deg)
            rec.update(calc_roll_deg=float(cr), calc_pitch_deg=float(cp),
                       R=np.asarray(est.result.transform.R).round(4).tolist(),
                       T=np.asarray(est.result.transform.t).round(2).tolist())  # fmt: skip
        recs.append(rec)
    df = pd.DataFrame(recs)
    md = [f"### {rig} rig", ""]
    for rec in recs:
        th = s1.GREENHOUSE_FRUITS[rec["fruit"] - 1]
        md += [f"**{rec['measurement_id']}** (fruit {rec['fruit']}): Table 3-1 angles (roll, "
               f"pitch) ours ({_fmt(rec.get('calc_roll_deg', np.nan))}, "
               f"{_fmt(rec.get('calc_pitch_deg', np.nan))}), true ({rec['true_roll_deg']:.2f}, "
               f"{rec['true_pitch_deg']:.2f}), thesis ({rec['thesis_roll_deg']:.2f}, "
               f"{rec['thesis_pitch_deg']:.2f}); cutting point error {_fmt(rec['err3d_m_mm'])} mm.",
               "", "```", "ours R                        | thesis R"]  # fmt: skip
        R = rec.get("R") or [[np.nan] * 3] * 3
        for a, b in zip(R, th["R"], strict=True):
            md.append(
                " ".join(f"{v:8.4f}" for v in a) + "    | " + " ".join(f"{v:8.4f}" for v in b)
            )
        T = rec.get("T") or [np.nan] * 3
        md += ["ours T (mm, frame M)          | thesis T (mm, the thesis's laser frame)",
               " ".join(f"{v:8.2f}" for v in T) + "    | " + " ".join(f"{v:8.2f}" for v in th["T"]),
               "```", ""]  # fmt: skip
    return "\n".join(md) + "\n", df


def _fit_figures(run: Any, out: Path, rig: str) -> list[str]:
    """Fig. 3-6/3-7 style: the scene's cloud, both fruits' clusters and the fitted models."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = with_metadata(run)
    ids = list(rows[rows["scenario"] == "prototype1_greenhouse"].measurement_id)[:2]
    if not ids:
        return []
    cfg = p1.GREENHOUSE_MODEL
    clouds, fits = [], []
    for mid in ids:
        m = run.measurements[mid]
        est = next(e for e in run.estimates if e.measurement_id == mid)
        pts = p1.points_of(m)
        labels = p1.dbscan_labels(pts, cfg.eps_mm, cfg.min_pts)
        if est.fitted:
            model = np.asarray(est.result.transform.apply(p1.model_samples(cfg)))
            from scipy.spatial import cKDTree

            d, _ = cKDTree(model).query(pts)
            lab = np.bincount(labels[(d < 10) & (labels >= 0)]).argmax() if np.any(d < 10) else -1
            clouds.append(pts[labels == lab])
            fits.append(model[::3])
        else:
            clouds.append(np.zeros((0, 3)))
            fits.append(np.zeros((0, 3)))
    scene = p1.crop(p1.points_of(run.measurements[ids[0]]))
    names = []
    for fname, (elev, azim), title in [
        ("fig_3_6_front.png", (0, 180), "front view"),
        ("fig_3_7_isometric.png", (25, 215), "isometric view"),
    ]:
        fig = plt.figure(figsize=(7, 6))
        ax = fig.add_subplot(projection="3d")
        ax.scatter(*scene[::4].T, s=1, c="0.75", label="cropped cloud")
        for i, (c, f) in enumerate(zip(clouds, fits, strict=True)):
            ax.scatter(*c.T, s=3, c="tab:red", label="fruit clusters" if i == 0 else None)
            ax.scatter(*f.T, s=1, c="tab:blue", alpha=0.5, label="fitted model" if i == 0 else None)
        ax.view_init(elev=elev, azim=azim)
        if elev == 0:
            ax.set_xticks([])  # the depth axis, seen end-on
        ax.set(xlabel="x [mm]", ylabel="y [mm]", zlabel="z [mm]",
               title=f"Greenhouse scene ({rig}): point clouds and fits, {title}")  # fmt: skip
        ax.set_aspect("equal")
        ax.legend(loc="upper left", fontsize=8)
        fig.tight_layout()
        fig.savefig(out / fname, dpi=110)
        plt.close(fig)
        names.append(fname)
    return names


def _timing(s: StudySettings, out: Path) -> pd.DataFrame:
    from .sim import prototype1 as s1

    rng = np.random.default_rng(int(s.timing_seed))
    m = s1.lab_measurement(75.0, 75.0, rng=rng, rig=s1.RIGS["thesis"])
    full = m.points
    n_sub = min(int(s.subset_points), len(full))
    subset = full[rng.choice(len(full), n_sub, replace=False)]
    thesis = dict(p1.THESIS_DBSCAN_TIMING)
    rows = []
    for what, pts, ref_n in [
        ("uncropped scan", full, 68_200),
        ("cropped to the harvesting area", p1.crop(full), 6_422),
        ("random subset, the thesis's cropped size", subset, 6_422),
    ]:
        rows.append({"cloud": what, "points": len(pts), "ours_s": p1.time_dbscan(pts),
                     "thesis_points": ref_n, "thesis_s": thesis[ref_n]})  # fmt: skip
    df = pd.DataFrame(rows)
    df.to_csv(out / "dbscan_timing.csv", index=False, float_format="%.4f")
    md = [
        "## DBSCAN (eps 15 mm, minPts 10): ours (scikit-learn) and the thesis's (MATLAB R2013b)",
        "",
        "| cloud | points | ours [s] | thesis points | thesis [s] |",
        "|---|---|---|---|---|",
    ]
    md += [f"| {r.cloud} | {r.points} | {r.ours_s:.3f} | {r.thesis_points} | {r.thesis_s:.2f} |"
           for r in df.itertuples()]  # fmt: skip
    md += ["", f"Ratio uncropped/cropped: ours {df.ours_s[0] / df.ours_s[1]:.1f}, thesis "
           f"{thesis[68_200] / thesis[6_422]:.1f} (different machines and implementations: "
           "compare the ratios, not the seconds)."]  # fmt: skip
    (out / "dbscan_timing.md").write_text("\n".join(md) + "\n")
    return df


def run(s: StudySettings, out_dir: str | Path, *, log: Callable[[str], Any] = print) -> dict:
    """Run the study (module doc) and write its outputs into ``out_dir``; returns the summary."""
    from . import io

    if s.task == "fit":
        return fit_study(s, out_dir, log=log)
    if s.task == "cpd":
        return cpd_study(s, out_dir, log=log)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if s.dataset_path:
        sources = {"dataset": Path(s.dataset_path).expanduser()}
    else:
        sources = {rig: lab_dataset(rig, s, log=log) for rig in s.rigs}
    all_lab, by_source, gh_md, gh_rows, figs = [], {}, [], [], []
    for rig, path in sources.items():
        ds = io.open_dataset(path)
        bar = None
        if s.progress:
            from tqdm.auto import tqdm

            bar = tqdm(total=len(ds.ids) * len(s.registrations), desc=f"prototype1 {rig}")
        for reg in s.registrations:
            cfgs = p1.config_from_mapping({"registration": reg})
            res = p1.estimate_dataset(ds, cfgs, progress=bar, keep_measurements=True)
            rows = with_metadata(res)
            rig_name = str(rows["rig"].dropna().iloc[0]) if rows["rig"].notna().any() else rig
            lab = lab_rows(rows)
            key = f"{rig_name} ({reg})"
            if len(lab):
                all_lab.append(lab)
                by_source[key] = lab
            md, df = _greenhouse(res, key, s, out)
            if len(df):
                gh_md.append(md)
                gh_rows.append(df)
                if s.figures and not figs and (rig_name == "thesis" or rig == list(sources)[-1]):
                    figs = _fit_figures(res, out, key)
        if bar is not None:
            bar.close()
    summary: dict[str, Any] = {"settings": dataclasses.asdict(s)}
    if all_lab:
        lab = pd.concat(all_lab, ignore_index=True)
        lab.to_csv(out / "lab_rows.csv", index=False, float_format="%.3f")
        thesis = p1.thesis_table_3_1().assign(source="thesis", table=0)
        ours = lab.rename(columns={"repeat": "table"}).assign(
            source=lambda d: (
                d["rig"] + " (" + d["registration"].str.replace("prototype1-", "") + ")"
            )
        )
        cols = ["source", "table", *p1.TABLE_3_1_COLUMNS]
        pd.concat([thesis[cols], ours[cols]], ignore_index=True).to_csv(
            out / "table_3_1.csv", index=False, float_format="%.2f"
        )
        text, summary["lab"] = lab_report(
            by_source, float(s.tolerance_deg), held_out=s.fit_splits[0]
        )
        (out / "table_3_1.md").write_text(text)
        log(text)
        summary["n_failed"] = int((lab.status != "ok").sum())
    if gh_rows:
        pd.concat(gh_rows, ignore_index=True).to_csv(out / "greenhouse_fits.csv", index=False)
        text = "## Greenhouse fits (Fig. 3-6/3-7): ours beside the thesis's printed R, T\n\n"
        text += "\n".join(gh_md)
        (out / "greenhouse.md").write_text(text)
        log(text)
        summary["figures"] = figs
    if s.timing:
        t = _timing(s, out)
        log((out / "dbscan_timing.md").read_text())
        summary["dbscan_s"] = t.set_index("cloud").ours_s.to_dict()
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    return summary


# ----------------------------------------------------------------------------------------------
# the thesis rig's fit (task=fit)

#: Held-out splits: ``pitch`` fits on Table 3-1's rows with set pitch 90 or 60 and predicts
#: the three with set pitch 75; ``roll`` the same with set roll.
FIT_SPLITS = ("pitch", "roll")
_AXES = ("roll", "pitch")


def estimation_bank(
    *,
    seed: int,
    repeats: int,
    slice_sd_mm: tuple[float, ...],
    angles_deg: tuple[float, ...] = (90.0, 75.0, 60.0),
    base: str = "thesis-assumed",
    progress: bool = False,
) -> pd.DataFrame:
    """The pipeline's own angle errors with an exact manipulator, per slice-offset level.

    For each level of ``slice_sd_mm`` the rig ``base`` with that slice-to-slice offset and the
    manipulator exact (no offset, no per-pose error) scans ``repeats`` Table 3-1 grids
    (:func:`pepperjax.sim.prototype1.lab_study`: in memory, the oracle segment; scan
    ``(repeat, roll, pitch)`` seeded by ``(seed, repeat, roll, pitch)``, the same draws at every
    level). Returns one row per scan: ``slice_sd_mm``, ``repeat``, ``status`` and Table 3-1's
    columns (error = set - calculated, so here minus the estimation error).
    """
    from .sim import prototype1 as s1

    frames = []
    for level in slice_sd_mm:
        rig = s1.RIGS[base].with_values(
            name=f"bank-{level:g}",
            slice_sd_mm=float(level),
            servo_bias_deg=(0.0, 0.0),
            servo_sd_deg=0.0,
            servo_sd_axes_deg=None,
            servo_level_sd_deg=None,
        )
        bar = None
        if progress:
            from tqdm.auto import tqdm

            def bar(it, level=level):
                return tqdm(
                    it, total=int(repeats) * len(angles_deg) ** 2, desc=f"bank slice {level:g} mm"
                )

        df = s1.lab_study(seed=seed, repeats=repeats, rig=rig, angles_deg=angles_deg, progress=bar)
        frames.append(df.assign(slice_sd_mm=float(level)))
    return pd.concat(frames, ignore_index=True)


@dataclasses.dataclass(frozen=True)
class RigFit:
    """The fit of the manipulator and slice-offset errors to some rows of Table 3-1.

    Model, per axis ``a`` (roll, pitch) and scan ``c`` (Table 3-1 angles, deg): the error
    ``e = set - calculated = -(b_a + u_a + s_a z) + g_c``, where the manipulator stands at
    ``true = set + b_a + u_a + s_a z`` (``z`` standard normal per scan and axis; ``u_a`` shared
    by the scans of one table at the same set angle of axis ``a``, ``N(0, tau_a^2)``) and
    ``g_c`` is the pipeline's own error at that setting (the estimation bank at slice-offset
    level ``slice_sd_mm``). A pure angle offset of the target adds to the error exactly in this
    approximation; ``g_c`` is taken as ``N(m_c, sigma_a^2)`` with ``m_c`` the bank's mean at
    setting ``c`` and ``sigma_a^2`` its pooled within-setting variance (``K`` scans each), so
    ``e_c - m_c ~ N(-b_a - u_a, V_a)``, ``V_a = s_a^2 + sigma_a^2 (1 + 1/K)``. Per level, ``b_a``
    (generalised least squares) and ``s_a >= 0``, ``tau_a >= 0`` are REML estimates: in closed
    form without the shared term (``level_effect=False``, ``tau_a = 0``), numerically with it.

    Identifiability: the errors determine ``b_a``, the total spread and how much of it the scans
    at one set angle share; the slice-offset level only has an upper bound (above it the
    pipeline's own error is wider than the errors, and the REML likelihood falls), and below it
    trades against ``s_a`` at an equal likelihood. The level chosen is the largest one at which
    both axes' ``s_a`` is not clipped at 0 (§3.2.4 reports "great slice-to-slice variations": as
    much of the spread to the sensor as the errors allow); if there is none, the one of highest
    REML likelihood summed over both axes.

    Fields: ``split`` (the held-out axis, :data:`FIT_SPLITS`), ``fit_rows`` / ``held_rows``
    (Table 3-1 rows), ``slice_sd_mm``, ``bias_deg`` / ``sd_deg`` / ``level_sd_deg`` ((roll,
    pitch): ``b``, ``s``, ``tau``), ``profile`` (one row per level: ``loglik``, ``b_*``, ``s_*``,
    ``tau_*``, ``sigma_*``), ``predicted`` (the held-out rows' predictive mean and std per axis,
    beside the thesis's; with the shared term, its part shared by the held-out rows of one table
    and set angle, ``pred_shared_sd_*``, and the group, ``group_*``), ``level_effect``.
    """

    split: str
    fit_rows: pd.DataFrame
    held_rows: pd.DataFrame
    slice_sd_mm: float
    bias_deg: tuple[float, float]
    sd_deg: tuple[float, float]
    profile: pd.DataFrame
    predicted: pd.DataFrame
    level_sd_deg: tuple[float, float] = (0.0, 0.0)
    level_effect: bool = False


def _bank_level(bank: pd.DataFrame, level: float) -> tuple[pd.DataFrame, dict, int]:
    """Per-setting bank means (``err_*``), pooled within-setting variances per axis, and K."""
    b = bank[(bank.slice_sd_mm == level) & (bank.status == "ok")]
    keys = ["set_roll_deg", "set_pitch_deg"]
    means = b.groupby(keys)[["err_roll_deg", "err_pitch_deg"]].mean()
    var = {}
    for a in _AXES:
        dev = b[f"err_{a}_deg"] - b.groupby(keys)[f"err_{a}_deg"].transform("mean")
        dof = len(b) - len(means)
        var[a] = float(np.sum(dev**2) / max(dof, 1))
    k = int(b.groupby(keys).size().min()) if len(b) else 0
    return means, var, k


def _split_rows(table: pd.DataFrame, split: str, held_angle: float = 75.0):
    held = table[f"set_{split}_deg"] == held_angle
    return table[~held], table[held]


def _groups(rows: pd.DataFrame, axis: str) -> list:
    """The shared-error group of each row for ``axis``: (table, set angle of that axis)."""
    rep = rows["repeat"] if "repeat" in rows else pd.Series(0, index=rows.index)
    return list(zip(rep.astype(int), rows[f"set_{axis}_deg"].astype(float), strict=True))


def _reml_one_way(r: np.ndarray, groups: list, floor: float, level_effect: bool) -> dict:
    """REML fit of ``r = mu + w_g + eps`` (``w_g ~ N(0, tau^2)`` per group, ``eps ~ N(0, V)``,
    ``V = floor + s^2``): ``mu`` (GLS), ``s``, ``tau`` (0 unless ``level_effect``), ``V``, the
    restricted log-likelihood, ``A = 1' Sigma^-1 1`` (the GLS precision of ``mu``)
    and ``groups`` (``{group: (n, mean residual)}``, for the BLUP). Without the shared term it is
    the closed form ``V = max(S / (n - 1), floor)``."""
    n = len(r)
    keys = sorted(set(groups))
    idx = np.array([keys.index(g) for g in groups])
    ng = np.bincount(idx, minlength=len(keys)).astype(float)
    Rg = np.bincount(idx, weights=r, minlength=len(keys))
    Qg = np.bincount(idx, weights=r**2, minlength=len(keys))

    def reml(V: float, t2: float) -> tuple[float, float, float]:
        d = V + ng * t2
        A = float(np.sum(ng / d))
        B = float(np.sum(Rg / d))
        rSr = float(np.sum(Qg - t2 * Rg**2 / d)) / V
        logdet = float(np.sum((ng - 1) * np.log(V) + np.log(d)))
        ll = -0.5 * ((n - 1) * np.log(2 * np.pi) + logdet + np.log(A) + rSr - B**2 / A)
        return ll, B / A, A

    groups = {g: (int(ng[i]), float(Rg[i] / ng[i])) for i, g in enumerate(keys)}
    S = float(np.sum((r - r.mean()) ** 2))
    if not level_effect:
        V = max(S / (n - 1), floor)
        ll, mu, A = reml(V, 0.0)
        return {"mu": mu, "s": float(np.sqrt(V - floor)), "tau": 0.0, "V": V, "loglik": ll,
                "free": bool(S / (n - 1) >= floor), "A": A, "groups": groups}  # fmt: skip
    from scipy.optimize import minimize

    def nll(p):
        return -reml(floor + p[0] ** 2, p[1] ** 2)[0]

    scale = float(np.sqrt(max(S / max(n - 1, 1), 1e-6)))
    best = None
    for s0, t0 in ((0.5, 0.5), (0.0, 1.0), (1.0, 0.0), (0.1, 0.1)):
        res = minimize(nll, [s0 * scale, t0 * scale], method="L-BFGS-B",
                       bounds=[(0.0, None), (0.0, None)])  # fmt: skip
        if best is None or res.fun < best.fun:
            best = res
    s_, t_ = (float(abs(v)) for v in best.x)
    V = floor + s_**2
    ll, mu, A = reml(V, t_**2)
    return {"mu": mu, "s": s_, "tau": t_, "V": V, "loglik": ll, "free": s_ > 1e-3, "A": A,
            "groups": groups}  # fmt: skip


def fit_rig(
    table: pd.DataFrame,
    bank: pd.DataFrame,
    *,
    split: str | None = "pitch",
    held_angle: float = 75.0,
    level_effect: bool = False,
) -> RigFit:
    """Fit the manipulator's per-axis offset and spread and the slice-offset level to the rows of
    ``table`` (Table 3-1's columns; several rows per setting allowed, a ``repeat`` column names
    the table of each) whose set ``split`` angle is not ``held_angle``; predict the held-out
    rows (model: :class:`RigFit`). ``split=None`` fits every row (nothing held out).
    ``level_effect``: fit the error shared per table and set angle too. ``bank``:
    :func:`estimation_bank`.
    """
    if split is not None and split not in FIT_SPLITS:
        raise InputError("split", split, f"expected one of {FIT_SPLITS} or None")
    if split is None:
        fit_rows, held = table, table.iloc[:0]
    else:
        fit_rows, held = _split_rows(table, split, held_angle)
    if len(fit_rows) < 3:
        raise InputError("table", len(fit_rows), "needs >= 3 rows to fit")
    keys = ["set_roll_deg", "set_pitch_deg"]
    prof, per_level, fits = [], {}, {}
    for level in sorted(set(bank.slice_sd_mm)):
        means, var, k = _bank_level(bank, level)
        if k < 2:
            continue
        rec: dict[str, Any] = {"slice_sd_mm": float(level), "K": k, "loglik": 0.0}
        for a in _AXES:
            m = means.reindex(pd.MultiIndex.from_frame(fit_rows[keys]))[f"err_{a}_deg"]
            r = fit_rows[f"err_{a}_deg"].to_numpy() - m.to_numpy()
            floor = var[a] * (1 + 1 / k)
            f = _reml_one_way(r, _groups(fit_rows, a), floor, level_effect)
            fits[(float(level), a)] = f
            rec["loglik"] += f["loglik"]
            rec.update(
                {
                    f"free_{a}": f["free"],
                    f"b_{a}": -f["mu"],
                    f"s_{a}": f["s"],
                    f"tau_{a}": f["tau"],
                    f"sigma_{a}": float(np.sqrt(var[a])),
                    f"V_{a}": f["V"],
                    f"n_{a}": len(r),
                }
            )
        prof.append(rec)
        per_level[float(level)] = means
    if not prof:
        raise InputError("bank", len(bank), "no level with >= 2 ok scans per setting")
    profile = pd.DataFrame(prof)
    free = profile.free_roll & profile.free_pitch
    if free.any():  # the largest level the errors' spread allows (see RigFit)
        i_best = int(profile[free].sort_values("slice_sd_mm").index[-1])
    else:
        i_best = int(profile.loglik.idxmax())
    best = profile.loc[i_best]
    means = per_level[float(best.slice_sd_mm)]
    pred = [{"set_roll_deg": r.set_roll_deg, "set_pitch_deg": r.set_pitch_deg} for r in
            held.itertuples()]  # fmt: skip
    for a in _AXES:
        f = fits[(float(best.slice_sd_mm), a)]
        V, t2, mu, A = f["V"], f["tau"] ** 2, f["mu"], f["A"]
        for rec, r, g in zip(pred, held.itertuples(), _groups(held, a), strict=True):
            m = float(means.loc[(r.set_roll_deg, r.set_pitch_deg), f"err_{a}_deg"])
            n_g, mean_g = f["groups"].get(g, (0, 0.0))
            k_g = n_g * t2 / (V + n_g * t2)  # BLUP shrinkage of the group's mean residual
            rec.update(
                {
                    f"thesis_err_{a}_deg": getattr(r, f"err_{a}_deg"),
                    f"pred_mean_{a}_deg": m + mu + k_g * (mean_g - mu),
                    f"pred_sd_{a}_deg": float(np.sqrt(V + t2 * (1 - k_g) + (1 - k_g) ** 2 / A)),
                }
            )
            if level_effect:
                rec[f"pred_shared_sd_{a}_deg"] = float(np.sqrt(t2 * (1 - k_g)))
                rec[f"group_{a}"] = f"{g[0]}:{g[1]:g}"
    return RigFit(
        split=str(split),
        fit_rows=fit_rows.reset_index(drop=True),
        held_rows=held.reset_index(drop=True),
        slice_sd_mm=float(best.slice_sd_mm),
        bias_deg=(float(best.b_roll), float(best.b_pitch)),
        sd_deg=(float(best.s_roll), float(best.s_pitch)),
        profile=profile,
        predicted=pd.DataFrame(pred),
        level_sd_deg=(float(best.tau_roll), float(best.tau_pitch)),
        level_effect=bool(level_effect),
    )


def fitted_rig(fit: RigFit, *, base: str = "thesis-assumed", name: str = "thesis-fit"):
    """The rig profile ``base`` with the fitted slice offset and manipulator errors."""
    from .sim import prototype1 as s1

    level = tuple(round(v, 2) for v in fit.level_sd_deg) if fit.level_effect else None
    return s1.RIGS[base].with_values(
        name=name,
        slice_sd_mm=round(fit.slice_sd_mm, 3),
        servo_bias_deg=tuple(round(v, 2) for v in fit.bias_deg),
        servo_sd_axes_deg=tuple(round(v, 2) for v in fit.sd_deg),
        servo_level_sd_deg=level,
    )


def _assumed_prediction(held: pd.DataFrame, bank: pd.DataFrame) -> pd.DataFrame | None:
    """The held-out rows' predictive mean/std under ``thesis-assumed`` (the same shortcut)."""
    from .sim import prototype1 as s1

    rig = s1.RIGS["thesis-assumed"]
    if float(rig.slice_sd_mm) not in set(bank.slice_sd_mm):
        return None
    means, var, k = _bank_level(bank, float(rig.slice_sd_mm))
    b = np.asarray(rig.servo_bias_deg, float)
    s = s1.servo_sd_of(rig)
    out = []
    for r in held.itertuples():
        rec = {"set_roll_deg": r.set_roll_deg, "set_pitch_deg": r.set_pitch_deg}
        for i, a in enumerate(_AXES):
            m = float(means.loc[(r.set_roll_deg, r.set_pitch_deg), f"err_{a}_deg"])
            rec.update(
                {
                    f"thesis_err_{a}_deg": getattr(r, f"err_{a}_deg"),
                    f"pred_mean_{a}_deg": m - b[i],
                    f"pred_sd_{a}_deg": float(np.sqrt(s[i] ** 2 + var[a] * (1 + 1 / k))),
                }
            )
        out.append(rec)
    return pd.DataFrame(out)


def _held_out_mae(pred: pd.DataFrame, *, n_draws: int = 20000, seed: int = 0) -> dict:
    """Predictive mean and 90 % range of the held-out rows' mean |error| per axis (Gaussian
    draws from ``pred``; rows of one ``group_*`` share their ``pred_shared_sd_*`` part), the
    thesis's value and its predictive quantile."""
    rng = np.random.default_rng(seed)
    out = {}
    for a in _AXES:
        mu, sd = pred[f"pred_mean_{a}_deg"].to_numpy(), pred[f"pred_sd_{a}_deg"].to_numpy()
        e = rng.standard_normal((n_draws, len(mu)))
        if f"group_{a}" in pred:  # rows of one table and set angle share part of the error
            sh = pred[f"pred_shared_sd_{a}_deg"].to_numpy()
            codes, groups = pd.factorize(pred[f"group_{a}"])
            zg = rng.standard_normal((n_draws, len(groups)))[:, codes]
            z = np.sqrt(np.maximum(sd**2 - sh**2, 0.0)) * e + sh * zg
        else:
            z = sd * e
        draws = np.abs(mu + z).mean(1)
        th = float(pred[f"thesis_err_{a}_deg"].abs().mean())
        lo, hi = np.quantile(draws, [0.05, 0.95])
        out[a] = {
            "thesis": th,
            "pred_mean": float(draws.mean()),
            "pred_lo": float(lo),
            "pred_hi": float(hi),
            "thesis_quantile": float(np.mean(draws <= th)),
        }
    return out


def _fit_markdown(fits: list[RigFit], bank: pd.DataFrame, s: StudySettings) -> tuple[str, dict]:
    md = [
        "## The thesis rig's fit to Table 3-1 with held-out rows",
        "",
        f"Estimation bank: seed {s.fit_seed}, {s.fit_repeats} tables of 9 scans per slice-offset "
        f"level ({', '.join(f'{v:g}' for v in s.fit_slice_sd_mm)} mm), manipulator exact, "
        f"{int((bank.status == 'ok').sum())} of {len(bank)} scans ok. Model and estimates: "
        "`pepperjax.prototype1_study.RigFit` (REML per level: closed form without the term "
        "shared per set angle, numerical with it).",
        "",
    ]
    summary: dict[str, Any] = {}
    for fit in fits:
        held_txt = (
            "none" if not len(fit.held_rows) else f"set {fit.split} 75 ({len(fit.held_rows)} rows)"
        )
        md += [
            f"### Split `{fit.split}`: fitted on {len(fit.fit_rows)} rows, held out {held_txt}",
            "",
            "| slice sd [mm] | REML log-lik | b roll | s roll | tau roll | sigma roll | b pitch | "
            "s pitch | tau pitch | sigma pitch |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in fit.profile.itertuples():
            md.append(
                f"| {r.slice_sd_mm:g} | {r.loglik:.2f} | {r.b_roll:.2f} | {r.s_roll:.2f} | "
                f"{r.tau_roll:.2f} | {r.sigma_roll:.2f} | {r.b_pitch:.2f} | {r.s_pitch:.2f} | "
                f"{r.tau_pitch:.2f} | {r.sigma_pitch:.2f} |"
            )
        md += [
            "",
            f"Fitted: slice offset {fit.slice_sd_mm:g} mm, manipulator offset (roll, pitch) "
            f"({fit.bias_deg[0]:.2f}, {fit.bias_deg[1]:.2f}) deg, per-pose std "
            f"({fit.sd_deg[0]:.2f}, {fit.sd_deg[1]:.2f}) deg, std shared per set angle "
            f"({fit.level_sd_deg[0]:.2f}, {fit.level_sd_deg[1]:.2f}) deg (b: true - set; tau: "
            "the error shared by a table's scans at one set angle, "
            + ("fitted" if fit.level_effect else "not fitted, 0")
            + "; sigma: the pipeline's own error std at that level).",
            "",
        ]
        rec: dict[str, Any] = {
            "slice_sd_mm": fit.slice_sd_mm,
            "bias_deg": fit.bias_deg,
            "sd_deg": fit.sd_deg,
            "level_sd_deg": fit.level_sd_deg,
            "level_effect": fit.level_effect,
            "profile": fit.profile.to_dict("records"),
        }
        if len(fit.held_rows):
            preds = {"fitted": fit.predicted}
            assumed = _assumed_prediction(fit.held_rows, bank)
            if assumed is not None:
                preds["thesis-assumed"] = assumed
            md += [
                "Held-out rows: the thesis's error beside the predictive mean +- std (deg):",
                "",
                "| set roll | set pitch | thesis err roll | "
                + " | ".join(f"{k} roll" for k in preds)
                + " | thesis err pitch | "
                + " | ".join(f"{k} pitch" for k in preds)
                + " |",
                "|---|---|---|" + "---|" * len(preds) + "---|" + "---|" * len(preds),
            ]
            for i, r in fit.predicted.iterrows():
                cells = [f"{r.set_roll_deg:g}", f"{r.set_pitch_deg:g}"]
                for a in _AXES:
                    cells.append(f"{r[f'thesis_err_{a}_deg']:.2f}")
                    cells += [
                        f"{p.iloc[i][f'pred_mean_{a}_deg']:.2f} +- "
                        f"{p.iloc[i][f'pred_sd_{a}_deg']:.2f}"
                        for p in preds.values()
                    ]
                md.append("| " + " | ".join(cells) + " |")
            md += [
                "",
                "Held-out mean |error| (over the held-out rows): the thesis's, and the "
                "predictive mean, 90 % range and the thesis's quantile in it:",
                "",
                "| rig | axis | thesis | predicted | 90 % range | thesis's quantile |",
                "|---|---|---|---|---|---|",
            ]
            rec["held_out"] = {}
            for name, p in preds.items():
                h = _held_out_mae(p)
                rec["held_out"][name] = h
                for a in _AXES:
                    md.append(
                        f"| {name} | {a} | {h[a]['thesis']:.2f} | {h[a]['pred_mean']:.2f} | "
                        f"{h[a]['pred_lo']:.2f}-{h[a]['pred_hi']:.2f} | "
                        f"{h[a]['thesis_quantile']:.2f} |"
                    )
            md.append("")
        summary[fit.split] = rec
    return "\n".join(md) + "\n", summary


def fit_study(s: StudySettings, out_dir: str | Path, *, log: Callable[[str], Any] = print) -> dict:
    """``task=fit``: the estimation bank (cached in ``cache_dir``), :func:`fit_rig` on Table 3-1
    for every split of ``fit_splits`` and on all rows, written to ``out_dir``:
    ``estimation_bank.csv``, ``rig_fit.md``, ``rig_fit.json`` (the first split's values are the
    ``thesis`` rig's)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    key = json.dumps([s.fit_seed, s.fit_repeats, list(s.fit_slice_sd_mm), list(s.angles_deg), 1])
    tag = hashlib.sha256(key.encode()).hexdigest()[:10]
    cache = Path(s.cache_dir).expanduser() / f"prototype1-bank-s{s.fit_seed}-{tag}.csv"
    if cache.exists():
        bank = pd.read_csv(cache)
    else:
        log(f"simulating the estimation bank ({cache})")
        bank = estimation_bank(
            seed=s.fit_seed,
            repeats=s.fit_repeats,
            slice_sd_mm=s.fit_slice_sd_mm,
            angles_deg=s.angles_deg,
            progress=s.progress,
        )
        cache.parent.mkdir(parents=True, exist_ok=True)
        bank.to_csv(cache, index=False)
    bank.to_csv(out / "estimation_bank.csv", index=False, float_format="%.4f")
    table = p1.thesis_table_3_1()
    lv = bool(s.fit_level_effect)
    fits = [fit_rig(table, bank, split=sp, level_effect=lv) for sp in s.fit_splits]
    fits.append(
        dataclasses.replace(fit_rig(table, bank, split=None, level_effect=lv), split="all rows")
    )
    text, summary = _fit_markdown(fits, bank, s)
    rig = fitted_rig(fits[0])
    text += (
        f"\nThe `thesis` rig (split `{fits[0].split}`): slice_sd_mm {rig.slice_sd_mm}, "
        f"servo_bias_deg {rig.servo_bias_deg}, servo_sd_axes_deg {rig.servo_sd_axes_deg}, "
        f"servo_level_sd_deg {rig.servo_level_sd_deg}.\n"
    )
    (out / "rig_fit.md").write_text(text)
    (out / "rig_fit.json").write_text(json.dumps(summary, indent=2, default=float))
    log(text)
    return summary


# ----------------------------------------------------------------------------------------------
# why CPD rigid does worse than ICP here (task=cpd)


def _front_half_discs(A: np.ndarray, length: float) -> np.ndarray:
    """Drop the end-disc samples of the half the scanner never sees (``x > 0`` in F, the side
    of the model :func:`pepperjax.prototype1.model_samples` leaves out of the side too)."""
    disc = np.isclose(A[:, 2], 0.0) | np.isclose(A[:, 2], length)
    return A[~(disc & (A[:, 0] > 1e-9))]


def cpd_variants(s: StudySettings) -> pd.DataFrame:
    """The lab cluster of every scan of ``repeats`` Table 3-1 grids per rig of ``rigs`` (seed
    ``seed``, in memory, oracle segment) fitted by ICP and by CPD rigid variants: with / without
    the scale, with the end discs whole, their front half, or none. One row per (scan, variant):
    Table 3-1 errors against the *true* angles (the pipeline's own error), the scale, and the
    cutting point's error (eq. 3-12, mm)."""
    from . import stem
    from .sim import prototype1 as s1

    cfg = p1.Prototype1Config()
    L = cfg.model_length_mm
    whole = p1.model_samples(cfg)
    models = {
        "whole discs": whole,
        "front half of the discs": _front_half_discs(whole, L),
        "no discs": p1.model_samples(p1.Prototype1Config(caps=False)),
    }
    variants = [("ICP", "whole discs", None)] + [
        (f"CPD rigid, {'scale' if sc else 'scale 1'}", m, sc)
        for sc in (True, False)
        for m in models
    ]
    rows = []
    for rig in s.rigs:
        it = s1.lab_test(seed=s.seed, repeats=s.repeats, rig=s1.RIGS[rig], angles_deg=s.angles_deg)
        for k, m in it:
            pts = m.points
            lab = p1.dbscan_labels(pts, cfg.eps_mm, cfg.min_pts)
            c, _ = p1.cluster_in_segment(pts, lab, m.segment, m.camera_M, fc=cfg.fc)
            X = pts[lab == c]
            cut_true = m.top_mm + cfg.delta_mm * m.axis
            for reg, model_name, sc in variants:
                A = models[model_name]
                fit = p1.icp(A, X) if sc is None else p1.fit_cpd(A, X, scale=sc)
                T = fit.transform
                M = np.asarray(T.A, float)
                r, p = p1.table_angles(*p1.axis_roll_pitch(M[:, 2]))
                cut = np.asarray(stem.cutting_point(T, cfg.model, cfg.delta_mm), float)
                rows.append({
                    "rig": rig, "repeat": k, "set_roll_deg": m.set_roll_deg,
                    "set_pitch_deg": m.set_pitch_deg, "registration": reg, "model": model_name,
                    "err_roll_deg": m.true_roll_deg - r, "err_pitch_deg": m.true_pitch_deg - p,
                    "scale": float(np.cbrt(abs(np.linalg.det(M)))),
                    "cut_err_mm": float(np.linalg.norm(cut - cut_true)),
                })  # fmt: skip
    return pd.DataFrame(rows)


def cpd_study(s: StudySettings, out_dir: str | Path, *, log: Callable[[str], Any] = print) -> dict:
    """``task=cpd``: :func:`cpd_variants`, written as ``cpd_variants.csv`` / ``.md``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    df = cpd_variants(s)
    df.to_csv(out / "cpd_variants.csv", index=False, float_format="%.4f")
    n = df.groupby(["rig", "registration", "model"], sort=False)
    md = [f"## ICP and CPD rigid variants on the same clusters (seed {s.seed}, {s.repeats} "
          "table(s) per rig; errors against the true angles, deg)", "",
          "| rig | registration | model | scans | mean err roll | mean err pitch | MAE roll | "
          "MAE pitch | max abs err | mean scale | cutting point err median [mm] |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    summary = []
    for (rig, reg, model), g in n:
        e = g[["err_roll_deg", "err_pitch_deg"]].to_numpy()
        rec = {"rig": rig, "registration": reg, "model": model, "n": len(g),
               "mean_roll": e[:, 0].mean(), "mean_pitch": e[:, 1].mean(),
               "mae_roll": np.abs(e[:, 0]).mean(), "mae_pitch": np.abs(e[:, 1]).mean(),
               "max_abs": np.abs(e).max(), "scale": g.scale.mean(),
               "cut_median_mm": g.cut_err_mm.median()}  # fmt: skip
        summary.append(rec)
        cells = [rig, reg, model, str(len(g))]
        cells += [f"{rec[k]:.2f}" for k in ("mean_roll", "mean_pitch", "mae_roll", "mae_pitch")]
        cells += [f"{rec['max_abs']:.2f}", f"{rec['scale']:.3f}", f"{rec['cut_median_mm']:.1f}"]
        md.append("| " + " | ".join(cells) + " |")
    text = "\n".join(md) + "\n"
    (out / "cpd_variants.md").write_text(text)
    log(text)
    return {"cpd_variants": summary}
