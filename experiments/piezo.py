"""``pepperjax piezo sweep | stability | detect``: the piezo sensor's tests of thesis §4.4.5.

* ``sweep`` -- frequency response 1-150 kHz in 100 Hz steps, repeated (Fig. 4-23): ``sweep.csv``,
  ``peaks.csv``, ``modes_fit.csv``, ``fig_4_23_sweep.png``; the drive frequency chosen by
  stability across the repeats.
* ``stability`` -- long runs at each candidate frequency (Fig. 4-24, 4-25): ``stability.csv``,
  ``fig_4_24_stability.png``, ``fig_4_25_fft.png``.
* ``detect`` -- the detector over simulated stems, leaves and manipulator movement: ROC over
  thresholds (``roc.csv``, ``fig_roc.png``), detection rate and false alarms per hour at the
  report thresholds (``detect_summary.csv``), stem drops (``stem_drops.csv``) and Fig. 4-31-like
  traces (``fig_4_31_traces.png``).

Input is the twin (``source=sim``; ``write_log=true`` also writes the packets to
``packets.mcap``) or a log (``source=mcap log_path=...``, the topic of
:mod:`pepperjax.touch.log`); both give :class:`~pepperjax.touch.Packets` and take the same path.
Outputs go to the Hydra run directory (the working directory of the job).
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

import jax
import matplotlib

matplotlib.use("Agg")
import numpy as np
import pandas as pd

from pepperjax import ConfigError, DataError
from pepperjax import touch as T
from pepperjax.config import piezo_spec, to_plain
from pepperjax.sim import piezo as sp
from pepperjax.touch import figures as F
from pepperjax.touch.study import THESIS_PIEZO, detect_study, stability_study, sweep_study

log = logging.getLogger("pepperjax.piezo")

__all__ = ["run"]


# ----------------------------------------------------------------------------- config helpers
def _detector_kw(cfg: Any, period_s: float) -> dict:
    return {
        "n_calib": cfg.detector.n_calib,
        "n_debounce": cfg.detector.n_debounce,
        "release": cfg.detector.release,
        "recal_period": max(1, round(cfg.detector.recal_period_s / period_s)),
    }


# ----------------------------------------------------------------------------- inputs
def _load_packets(cfg: Any, timeline_fn) -> tuple[T.Packets, dict]:
    """Packets from the twin (``timeline_fn(key) -> Timeline``) or from ``log_path``."""
    source = cfg.source
    if source == "mcap":
        from hydra.utils import to_absolute_path

        path = cfg.log_path
        if not path:
            raise ConfigError("log_path", path, "missing: the MCAP log to read (source=mcap)")
        pk = T.read_packets(to_absolute_path(path))
        return pk, {"source": "mcap", "log_path": path}
    if source != "sim":
        raise ConfigError("source", source, "one of 'sim', 'mcap'")
    key = jax.random.key(cfg.seed)
    k_tl, k_sim = jax.random.split(key)
    spec = piezo_spec(to_plain(cfg.get("sensor")))
    tl = timeline_fn(k_tl, spec)
    level = cfg.level
    if level == "energies":
        e = np.asarray(sp.simulate_energies(tl, spec, key=k_sim), dtype=np.float64)
        pk = T.Packets(
            np.zeros((tl.n_packets, 2), np.uint16), tl.t_s, tl.drive_hz, truth=tl.truth()
        )
        return pk, {"source": "sim", "level": "energies", "energies": e, "spec": spec}
    if level != "packets":
        raise ConfigError("level", level, "one of 'packets', 'energies'")
    pk = sp.simulate_packets(tl, spec, key=k_sim)
    if cfg.write_log:
        T.write_packets("packets.mcap", pk)
    return pk, {"source": "sim", "level": "packets", "spec": spec}


def _energies_of(packets: T.Packets, meta: dict) -> np.ndarray:
    """The energies the twin drew directly, else eq. 4-10 of every packet."""
    return meta["energies"] if "energies" in meta else T.packet_energies(packets)


# ----------------------------------------------------------------------------- sweep
def _sweep(cfg: Any) -> dict:
    f0 = cfg.piezo_task.f_start_hz
    f1 = cfg.piezo_task.f_stop_hz
    step = cfg.piezo_task.step_hz
    reps = cfg.piezo_task.n_repeats
    if not (0 < f0 < f1 and step > 0):
        raise ConfigError("piezo_task.step_hz", step, "need 0 < f_start_hz < f_stop_hz, step > 0")
    if reps < 2:
        raise ConfigError("piezo_task.n_repeats", reps, "need >= 2 repeats to judge stability")
    grid = np.arange(f0, f1 + 0.5 * step, step)
    period = cfg.piezo_task.period_s
    pk, meta = _load_packets(
        cfg, lambda k, spec: sp.sweep_timeline(grid, n_repeats=reps, period_s=period)
    )
    e = _energies_of(pk, meta)
    st = sweep_study(pk.drive_frequency_hz, e, fit=bool(cfg.piezo_task.fit),
                     n_fit_modes=int(cfg.piezo_task.n_fit_modes))  # fmt: skip
    freqs, table, peaks, choice, fit = st
    mean, std = table.mean(axis=0), table.std(axis=0, ddof=1)
    df = pd.DataFrame({"freq_hz": freqs, "mean": mean, "std": std})
    for r in range(table.shape[0]):
        df[f"rep{r}"] = table[r]
    df.to_csv("sweep.csv", index=False, float_format="%.3f")
    pd.DataFrame(peaks._asdict()).to_csv("peaks.csv", index=False, float_format="%.4f")

    if fit is not None:
        pd.DataFrame({"freq_hz": fit.freq_hz, "q": fit.q, "gain": fit.gain}).to_csv(
            "modes_fit.csv", index=False, float_format="%.4f"
        )

    F.plot_sweep(freqs, table, peaks, choice, "fig_4_23_sweep.png")
    summary = {
        "task": "sweep",
        **{k: v for k, v in meta.items() if k in ("source", "level", "log_path")},
        "n_frequencies": int(freqs.size),
        "n_repeats": int(table.shape[0]),
        "peaks_hz": [float(x) for x in peaks.freq_hz[:6]],
        "chosen_drive_hz": choice.frequency_hz,
        "candidate_cv": dict(
            zip(map(float, choice.candidates_hz), map(float, choice.cv), strict=True)
        ),
        "thesis_peaks_khz": THESIS_PIEZO["peaks_khz"],
        "fit_ok": None if fit is None else fit.ok,
    }
    return summary


# ----------------------------------------------------------------------------- stability
def _stability(cfg: Any) -> dict:
    cands = [float(x) for x in list(cfg.piezo_task.candidates_hz)]
    n_runs = cfg.piezo_task.n_runs
    n_pk = cfg.piezo_task.n_packets
    period = cfg.piezo_task.period_s
    if n_runs < 1 or n_pk < 200:
        raise ConfigError("piezo_task.n_packets", n_pk, "need n_runs >= 1 and >= 200 packets")

    source = cfg.source
    if source == "sim":
        # every run is a fresh switch-on of the sensor: its own gain, drift and noise
        spec = piezo_spec(to_plain(cfg.get("sensor")))
        key = jax.random.key(cfg.seed)
        tl = sp.stability_session(cands, n_runs=n_runs, n_packets=n_pk, period_s=period)
        runs = []
        lvl = cfg.level
        for i in range(len(cands) * n_runs):
            sl = slice(i * n_pk, (i + 1) * n_pk)
            sub = sp.Timeline(*(a[sl] for a in tl))
            ki = jax.random.fold_in(key, i)
            if lvl == "energies":
                runs.append((None, np.asarray(sp.simulate_energies(sub, spec, key=ki))))
            else:
                p = sp.simulate_packets(sub, spec, key=ki)
                runs.append((p.samples[0], _energies_of(p, {})))
        drive = np.repeat(cands, n_runs * n_pk)
        e = np.concatenate([r[1] for r in runs])
        run_id = np.tile(np.repeat(np.arange(n_runs), n_pk), len(cands))
        first = [runs[i * n_runs][0] for i in range(len(cands))]
        meta = {"source": "sim", "level": lvl}
    else:
        pk, meta = _load_packets(cfg, None)
        e = _energies_of(pk, meta)
        drive = pk.drive_frequency_hz
        run_id = pk.truth.trial if pk.truth is not None else np.zeros(len(pk), np.int32)
        cands = [float(x) for x in np.unique(drive)]
        first = [pk.samples[np.flatnonzero(drive == c)[0]] for c in cands]
    st = stability_study(e, drive, run_id, candidates_hz=cands)
    st.runs.to_csv("stability.csv", index=False, float_format="%.5f")
    by, chosen = st.by_drive, st.chosen_hz
    F.plot_stability(st.traces, by, chosen, "fig_4_24_stability.png")
    if all(s is not None and np.size(s) > 2 for s in first):
        F.plot_packet_spectra(cands, first, "fig_4_25_fft.png")
    return {
        "task": "stability",
        **{k: v for k, v in meta.items() if k in ("source", "level", "log_path")},
        "cv": {float(k): float(v) for k, v in by["cv"].items()},
        "max_drift": {float(k): float(v) for k, v in by["drift"].items()},
        "chosen_drive_hz": chosen,
        "thesis": {
            "cv_49.4k": THESIS_PIEZO["cv_49k"],
            "cv_71k": THESIS_PIEZO["cv_71k"],
            "drift_71k": THESIS_PIEZO["drift_71k"],
            "drift_49.4k": THESIS_PIEZO["drift_49k"],
        },
    }


# ----------------------------------------------------------------------------- detect
def _detect(cfg: Any) -> dict:
    drive = cfg.piezo_task.drive_hz
    n_stems = cfg.piezo_task.n_stems
    n_leaves = cfg.piezo_task.n_leaves
    minutes = cfg.piezo_task.movement_minutes
    period = cfg.piezo_task.period_s
    th = list(cfg.piezo_task.thresholds)
    report = [float(x) for x in list(cfg.piezo_task.report_thresholds)]
    if n_stems < 1 or n_leaves < 0 or minutes < 0:
        raise ConfigError("piezo_task.n_stems", n_stems, "need >= 1 stem, >= 0 leaves/minutes")
    thresholds = np.unique(np.concatenate([np.asarray(th, dtype=float), report]))

    def timeline(key, spec):
        return sp.detection_session(
            key=key, spec=spec, n_stems=n_stems, n_leaves=n_leaves,
            movement_minutes=minutes, drive_hz=drive, period_s=period,
        )  # fmt: skip

    t0 = time.perf_counter()
    pk, meta = _load_packets(cfg, timeline)
    e = _energies_of(pk, meta)
    if pk.truth is None:
        raise DataError("detect needs a log with the /piezo/truth topic (kind, trial, recalibrate)")
    period = float(np.median(np.diff(pk.stamp_s))) if len(pk) > 1 else period
    det = _detector_kw(cfg, period)
    roc, traces, summ, dd = detect_study(
        e, pk.truth, thresholds=thresholds, report=report, period_s=period, detector=det
    )
    roc.to_csv("roc.csv", index=False, float_format="%.5f")
    summ.to_csv("detect_summary.csv", index=False, float_format="%.4f")
    dd.to_csv("stem_drops.csv", index=False, float_format="%.5f")
    F.plot_roc(roc, report, "fig_roc.png")
    ref = int(np.argmin(np.abs(thresholds - 0.065)))
    F.plot_traces(
        e, pk, traces, ref, float(thresholds[ref]), period, cfg.piezo_task.n_traces,
        "fig_4_31_traces.png",
    )
    at = {
        f"{r.threshold * 100:.1f}%": {
            "detection_rate": round(float(r.detection_rate), 4),
            "leaf_detection_rate": round(float(r.leaf_detection_rate), 4),
            "false_alarms_per_hour": round(float(r.false_alarms_per_hour), 3),
            "false_alarms_per_hour_95ub": round(float(r.false_alarms_per_hour_95ub), 3),
            "median_latency_packets": float(r.median_latency_packets),
        }
        for r in summ.itertuples()
    }
    return {
        "task": "detect",
        **{k: v for k, v in meta.items() if k in ("source", "level", "log_path")},
        "n_packets": len(pk),
        "hours_outside_stem_contact": float(
            np.count_nonzero(pk.truth.kind != sp.STEM) * period / 3600
        ),
        "at_thresholds": at,
        "stem_drop": {
            "min": float(dd["drop"].min()) if len(dd) else None,
            "mean": float(dd["drop"].mean()) if len(dd) else None,
            "max": float(dd["drop"].max()) if len(dd) else None,
            "thesis_min_mean_max": (
                THESIS_PIEZO["stem_drop_min"],
                THESIS_PIEZO["stem_drop_mean"],
                THESIS_PIEZO["stem_drop_max"],
            ),
        },
        "seconds": round(time.perf_counter() - t0, 2),
    }


# ----------------------------------------------------------------------------- entry
TASKS = {"sweep": _sweep, "stability": _stability, "detect": _detect}


def run(cfg: Any) -> dict[str, Any]:
    """Hydra task of ``pepperjax piezo WORD`` (config ``piezo.yaml``, group ``piezo_task``)."""
    name = cfg.piezo_task.name
    if name not in TASKS:
        raise ConfigError("piezo_task.name", name, f"one of {sorted(TASKS)}")
    piezo_spec(to_plain(cfg.get("sensor")))  # validate the sensor overrides before any work
    _detector_kw(cfg, 0.013)
    out = TASKS[name](cfg)
    Path("summary.json").write_text(json.dumps(out, indent=2, default=float))
    log.info("piezo %s: %s", name, json.dumps(out, default=float))
    print(json.dumps(out, indent=2, default=float))
    return out
