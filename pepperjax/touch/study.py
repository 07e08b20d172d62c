"""The piezo sensor's studies of thesis §4.4.5 as functions of packet energies and their truth.

* :func:`sweep_study` -- the frequency response (Fig. 4-23): the sweep table, its peaks, the
  drive frequency chosen by stability across the repeats and, optionally, the fitted modes;
* :func:`detect_study` -- the detector over a session with truth: ROC, the report thresholds,
  stem drops;
* :func:`stability_study` -- long runs at candidate drive frequencies (Fig. 4-24): coefficient
  of variation and drift per run, the drive frequency with the smallest mean CV;
* :func:`stem_drops` -- the relative energy drop of each stem contact against the free,
  moving packets before it in the same trial (the thesis's 11.18-73.15 %, mean 31.37 %);
* :func:`thresholds_summary` -- the ROC of :func:`~pepperjax.touch.detection_roc` at the
  thresholds to report.

``THESIS_PIEZO`` holds the thesis's figures these studies are compared with.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from .fitting import fit_modes
from .log import STEM, PacketTruth
from .scoring import detection_roc, sweep_table
from .signal import choose_drive_frequency, stability_stats, sweep_peaks

__all__ = [
    "THESIS_PIEZO",
    "DetectStudy",
    "StabilityStudy",
    "SweepStudy",
    "detect_study",
    "stability_study",
    "stem_drops",
    "sweep_study",
    "thresholds_summary",
]

#: The thesis's piezo figures (§4.4.5): resonances, stability (std/mean) at the two candidate
#: drives, drift over 10 minutes, and the stem-contact drop over 25 stems.
THESIS_PIEZO = {
    "peaks_khz": (49.4, 71.0),
    "cv_49k": 0.12,
    "cv_71k": 0.013,
    "drift_49k": 0.021,
    "drift_71k": 0.0173,
    "stem_drop_min": 0.1118,
    "stem_drop_mean": 0.3137,
    "stem_drop_max": 0.7315,
}


class StabilityStudy(NamedTuple):
    """``runs``: one row per (drive, run) with mean, std, cv, drift; ``by_drive``: cv (mean over
    runs), drift (max), mean per drive frequency; ``chosen_hz``: the drive with the lowest cv;
    ``traces``: each drive's energy series, one array per run."""

    runs: pd.DataFrame
    by_drive: pd.DataFrame
    chosen_hz: float
    traces: dict[float, list[np.ndarray]]


def stability_study(
    energies: np.ndarray, drive_hz: np.ndarray, run_id: np.ndarray, *, candidates_hz=None
) -> StabilityStudy:
    """Stability of the packet energy per drive frequency and run (Fig. 4-24).

    ``energies``, ``drive_hz``, ``run_id``: (P,) per packet. ``candidates_hz``: the drives in the
    order to report (default: the distinct values of ``drive_hz``).
    """
    cands = [float(c) for c in (np.unique(drive_hz) if candidates_hz is None else candidates_hz)]
    rows, traces = [], {}
    for c in cands:
        m = drive_hz == c
        for r in np.unique(run_id[m]):
            er = energies[m & (run_id == r)]
            st = stability_stats(er)
            rows.append(
                {
                    "drive_hz": c,
                    "run": int(r),
                    "mean": float(st.mean),
                    "std": float(st.std),
                    "cv": float(st.cv),
                    "drift": float(st.drift),
                }
            )
            traces.setdefault(c, []).append(er)
    runs = pd.DataFrame(rows)
    by = runs.groupby("drive_hz").agg(
        cv=("cv", "mean"), drift=("drift", "max"), mean=("mean", "mean")
    )
    return StabilityStudy(runs, by, float(by["cv"].idxmin()), traces)


def stem_drops(energies: np.ndarray, truth: PacketTruth) -> pd.DataFrame:
    """One row per stem trial: contact force (N), position, and the drop ``1 - mean(E during
    contact) / mean(E of the moving, free packets before it)``, as the thesis measured it."""
    tr, kind = truth.trial, truth.kind
    idx = np.arange(len(kind))
    drops = []
    for i in np.unique(tr[kind == STEM]):
        c = (tr == i) & (kind == STEM)
        first = np.flatnonzero(c)[0]
        before = (tr == i) & (idx < first) & truth.moving
        if before.any():
            drops.append(
                {
                    "trial": int(i),
                    "force_n": float(truth.force_n[first]),
                    "position": float(truth.position[first]),
                    "drop": float(1.0 - energies[c].mean() / energies[before].mean()),
                }
            )
    return pd.DataFrame(drops, columns=["trial", "force_n", "position", "drop"])


def thresholds_summary(roc: pd.DataFrame, report: list[float]) -> pd.DataFrame:
    """The rows of a detection ROC at the thresholds in ``report`` (relative drops)."""
    return roc[np.isin(roc["threshold"].round(6), np.round(report, 6))]


class SweepStudy(NamedTuple):
    """``freqs_hz`` (F,) and ``table`` (R, F) of the sweep (one row per repeat), its ``peaks``,
    the drive ``choice`` (:func:`~pepperjax.touch.choose_drive_frequency`) and the fitted modes
    (``fit``, None when not asked for or with no peak)."""

    freqs_hz: np.ndarray
    table: np.ndarray
    peaks: Any
    choice: Any
    fit: Any


def sweep_study(
    drive_hz: np.ndarray, energies: np.ndarray, *, fit: bool = True, n_fit_modes: int = 6
) -> SweepStudy:
    """The frequency-response test of Fig. 4-23 from a stream of packets at repeated drive
    frequencies: the table, its peaks, the drive chosen by stability across the repeats, and the
    resonance modes (eq. 4-7) fitted at the ``n_fit_modes`` highest peaks."""
    freqs, table = sweep_table(drive_hz, energies)
    peaks = sweep_peaks(freqs, table)
    choice = choose_drive_frequency(freqs, table)
    n_fit = min(int(n_fit_modes), peaks.freq_hz.size)
    modes = fit_modes(freqs, table, np.sort(peaks.freq_hz[:n_fit])) if fit and n_fit > 0 else None
    return SweepStudy(freqs, table, peaks, choice, modes)


class DetectStudy(NamedTuple):
    """``roc`` (one row per threshold), the detector ``traces`` per threshold, ``summary`` (the
    report thresholds, :func:`thresholds_summary`) and the stem ``drops`` (:func:`stem_drops`)."""

    roc: pd.DataFrame
    traces: Any
    summary: pd.DataFrame
    drops: pd.DataFrame


def detect_study(
    energies: np.ndarray,
    truth: PacketTruth,
    *,
    thresholds: Sequence[float] | np.ndarray,
    report: Sequence[float] | np.ndarray,
    period_s: float,
    detector: Mapping[str, Any],
) -> DetectStudy:
    """The detector over a session with truth (§4.4.5): its ROC over the union of
    ``thresholds`` and ``report``, the figures at the ``report`` thresholds, the stem drops."""
    th = np.unique(np.concatenate([np.asarray(thresholds, float), np.asarray(report, float)]))
    roc, traces = detection_roc(energies, truth, th, period_s=period_s, detector=detector)
    summary = thresholds_summary(roc, [float(x) for x in report])
    return DetectStudy(roc, traces, summary, stem_drops(energies, truth))
