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
    "StudySettings",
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

    ``seed``: the datasets' seed (the pipeline was developed on seed 0; report others);
    ``repeats``: tables per rig (one scan per setting each); ``rigs``: profiles of
    :data:`pepperjax.sim.prototype1.RIGS`; ``registrations``: ``icp`` (the thesis's SVD fit with
    closest-point pairs) and/or ``cpd`` (CPD rigid); ``n_greenhouse``: two-fruit scenes per
    dataset; ``dataset_path``: an existing ``prototype1`` dataset instead of the cached ones;
    ``cache_dir``: where the cached datasets live.
    """

    seed: int = 1
    repeats: int = 10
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

    def __post_init__(self):
        from .sim import prototype1 as s1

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
    flat.update(d)
    known = {f.name for f in dataclasses.fields(StudySettings)}
    for k in flat:
        if k not in known:
            raise InputError(k, flat[k], f"unknown key; known: {sorted(known)}")
    for k in ("rigs", "registrations"):
        if k in flat:
            flat[k] = tuple(str(v) for v in flat[k])
    if "angles_deg" in flat:
        flat["angles_deg"] = tuple(float(v) for v in flat["angles_deg"])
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

    key = json.dumps([rig, s.seed, s.repeats, list(s.angles_deg), s.n_greenhouse, 2])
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


def lab_report(by_source: dict[str, pd.DataFrame], tol: float) -> tuple[str, dict]:
    """Markdown of Table 3-1 beside the thesis's and the per-set-angle mean absolute errors,
    judged table by table (``repeat`` = table), and its summary per source (``n_tables``,
    ``n_tables_within``, ``cells_inside_90``, ``mean_deg``, ``per_table_within``)."""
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
        inside = int(((lo <= ref.loc[["roll", "pitch"], cols].to_numpy())
                      & (ref.loc[["roll", "pitch"], cols].to_numpy() <= hi)).sum())  # fmt: skip
        verdict.append(
            f"- {name}: {n_pass} of {len(per)} tables within {tol:g} deg of the thesis at every "
            f"set angle (roll and pitch); the thesis's value is inside our 90 % range in "
            f"{inside} of {stack.shape[1] * stack.shape[2]} cells."
        )
        summary[name] = {
            "n_tables": len(per), "n_tables_within": n_pass, "cells_inside_90": inside,
            "mean_deg": {a: dict(zip(cols, mean[i].round(3).tolist(), strict=True))
                         for i, a in enumerate(("roll", "pitch"))},
            "per_table_within": within.all(axis=(1, 2)).tolist(),
        }  # fmt: skip
    out += ["", "### Within tolerance, table by table", "", *verdict, ""]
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
        text, summary["lab"] = lab_report(by_source, float(s.tolerance_deg))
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
