"""Side-by-side comparison of our tables with the thesis's (Markdown for the terminal and docs)."""

from __future__ import annotations

import numpy as np
import pandas as pd

__all__ = ["compare_table_3_2", "compare_table_3_3", "largest_differences", "to_markdown"]


def to_markdown(df: pd.DataFrame, *, floatfmt: str = ".1f") -> str:
    """A GitHub Markdown table (no extra dependency: ``tabulate`` is not needed)."""
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for _, row in df.iterrows():
        cells = []
        for v in row.to_numpy():
            if isinstance(v, float | np.floating):
                cells.append("" if np.isnan(v) else format(float(v), floatfmt))
            else:
                cells.append(str(v))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _merge(ours: pd.DataFrame, thesis: pd.DataFrame, keys: list[str], cols: list[str]):
    m = ours[keys + cols].merge(thesis[keys + cols], on=keys, how="outer", suffixes=("", "_thesis"))
    return m


def compare_table_3_2(ours: pd.DataFrame, thesis: pd.DataFrame) -> pd.DataFrame:
    """Total-error means per position, ours beside the thesis's, for both methods."""
    keys = ["rot_beta_deg", "rot_alpha_deg"]
    cols = [c for c in ("aff_total_mean", "rig_total_mean") if c in ours.columns]
    m = _merge(ours, thesis, keys, cols)
    order = keys + [x for c in cols for x in (c, f"{c}_thesis")]
    return m[order].sort_values(keys).reset_index(drop=True)


def compare_table_3_3(ours: pd.DataFrame, thesis: pd.DataFrame) -> pd.DataFrame:
    """Table 3-3 totals, ours beside the thesis's."""
    cols = [c for c in ("aff_total_pct", "rig_total_pct") if c in ours.columns]
    m = _merge(ours, thesis, ["limit_mm"], cols)
    return m[["limit_mm"] + [x for c in cols for x in (c, f"{c}_thesis")]]


def largest_differences(ours: pd.DataFrame, thesis: pd.DataFrame, *, k: int = 8) -> pd.DataFrame:
    """The k cells of Table 3-2 (means) where ours and the thesis's differ most."""
    keys = ["rot_beta_deg", "rot_alpha_deg"]
    cols = [c for c in thesis.columns if c.endswith("_mean") and c in ours.columns]
    m = ours[keys + cols].merge(thesis[keys + cols], on=keys, suffixes=("", "_thesis"))
    recs = []
    for _, row in m.iterrows():
        for c in cols:
            a, b = row[c], row[f"{c}_thesis"]
            if np.isfinite(a) and np.isfinite(b):
                recs.append(
                    {
                        **{k_: row[k_] for k_ in keys},
                        "cell": c,
                        "ours": a,
                        "thesis": b,
                        "diff": a - b,
                    }
                )
    d = pd.DataFrame(recs)
    if d.empty:
        return d
    return (
        d.reindex(d["diff"].abs().sort_values(ascending=False).index).head(k).reset_index(drop=True)
    )
