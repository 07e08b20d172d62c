"""``pepperjax report SWEEP_DIR [--metric M] [--descending]``: one table over a sweep's runs.

Reads every ``metrics.json`` below SWEEP_DIR (one per run, written by ``pepperjax estimate`` /
``sweep``), makes one row per (run, method) with the run's overrides as columns, sorts by the chosen
metric and writes ``report.md``, ``report.csv`` and ``report.parquet`` into SWEEP_DIR.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

from pepperjax import InputError
from pepperjax.evaluation import collect_sweep, to_markdown

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``pepperjax report``."""
    p = argparse.ArgumentParser(prog="pepperjax report", description=__doc__.splitlines()[0])
    p.add_argument("sweep_dir")
    p.add_argument("--metric", default="mean_total_mm", help="column to sort by")
    p.add_argument("--descending", action="store_true")
    a = p.parse_args(list(argv) if argv is not None else None)
    df = collect_sweep(a.sweep_dir)
    if a.metric not in df.columns:
        raise InputError("--metric", a.metric, f"not a column; have {sorted(df.columns)}")
    df = df.sort_values(a.metric, ascending=not a.descending, na_position="last")
    root = Path(a.sweep_dir)
    df.to_csv(root / "report.csv", index=False)
    df.to_parquet(root / "report.parquet", index=False)
    shown = df.drop(columns=[c for c in df.columns if c.startswith("status.")])
    md = to_markdown(shown, floatfmt=".2f")
    (root / "report.md").write_text(md + "\n")
    print(md)
    failed = df[df["failed"].notna()] if "failed" in df.columns else df.iloc[:0]
    if len(failed):
        print(f"\n{len(failed)} failed run(s):")
        for _, r in failed.iterrows():
            print(f"  {r['run']}: {r['failed']}")
    print(f"\n{len(df)} rows; written {root / 'report.md'}, report.csv, report.parquet")
    return 0
