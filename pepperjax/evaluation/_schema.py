"""The results table (``results.parquet``): one documented schema, one row per measurement and
method.

:data:`COLUMNS` describes every column :func:`pepperjax.evaluation.estimate_rows` writes and the
columns the posterior and the greenhouse scoring add: meaning, unit, frame, dtype and the statuses
for which it has a value. Frames: ``M`` the measurement frame (LIDAR, mm, x forward, z up), ``P``
the angle-test platform frame (eq. 3-26), ``image`` the recognition image. A column whose name
matches a pattern (``t_{stage}_s``) is described by it. :func:`schema_markdown` renders the table
(``docs/results_schema.md``); :func:`write_results` writes the rows with the schema as Parquet
metadata (key ``pepperjax.schema``).
"""

from __future__ import annotations

import fnmatch
import json
from collections.abc import Iterable
from dataclasses import asdict, dataclass
from pathlib import Path

import pandas as pd

from .._errors import InputError
from .._status import Status

__all__ = [
    "COLUMNS",
    "SCHEMA_KEY",
    "Column",
    "describe",
    "schema_markdown",
    "undescribed",
    "write_results",
]

SCHEMA_KEY = "pepperjax.schema"
"""Parquet metadata key under which :func:`write_results` stores the schema (JSON)."""

_ALL = "all"
_FITTED = "ok, dbscan_split, dbscan_merged"


@dataclass(frozen=True)
class Column:
    """One column of the results table.

    ``name`` may be a pattern (``fnmatch``, e.g. ``t_*_s``). ``filled`` names the statuses for
    which the column has a value (NaN / -1 / empty otherwise).
    """

    name: str
    dtype: str
    unit: str
    frame: str
    meaning: str
    filled: str = _ALL


def _xyz(prefix: str, unit: str, frame: str, what: str, filled: str) -> list[Column]:
    return [
        Column(f"{prefix}{a}", "float64", unit, frame, f"{what}, {a} component", filled)
        for a in "xyz"
    ]


_STATUSES = ", ".join(s.value for s in Status)

COLUMNS: tuple[Column, ...] = (
    Column("measurement_id", "string", "", "", "Id of the measurement (its file's stem)."),
    Column("method", "string", "", "", "CPD method: 'rigid' (with scale) or 'affine'."),
    Column(
        "fruit_id",
        "Int64 or string",
        "",
        "",
        "Fruit of the measurement: an integer when every id of the run is a number, else text; "
        "missing -> <NA> / ''.",
    ),
    Column("alpha_deg", "float64", "deg", "P", "Platform angle alpha (angle test; NaN else)."),
    Column("beta_deg", "float64", "deg", "P", "Platform angle beta (angle test; NaN else)."),
    Column("occlusion", "string", "", "", "Greenhouse occlusion type ('' outside greenhouse)."),
    Column("status", "string", "", "", f"Outcome (pepperjax.Status): one of {_STATUSES}."),
    Column("reason", "string", "", "", "Why the status is not 'ok' ('' when nothing to say)."),
    Column("ex_mm", "float64", "mm", "P", "|computed - true| cutting point, x axis.", _FITTED),
    Column("ey_mm", "float64", "mm", "P", "|computed - true| cutting point, y axis.", _FITTED),
    Column("ez_mm", "float64", "mm", "P", "|computed - true| cutting point, z axis.", _FITTED),
    Column(
        "total_mm", "float64", "mm", "P", "sqrt(ex^2 + ey^2 + ez^2) (thesis §3.3.3).", _FITTED
    ),
    *_xyz("cp_", "mm", "P", "Computed cutting point", _FITTED),
    *_xyz("true_", "mm", "P", "True (set) cutting point, eq. 3-25", "angle test"),
    *_xyz("cp_m_", "mm", "M", "Computed cutting point", _FITTED),
    *_xyz("true_m_", "mm", "M", "True cutting point", "truth known"),
    Column(
        "err3d_m_mm", "float64", "mm", "M", "|computed - true| cutting point (3-D).", _FITTED
    ),
    Column("roll_deg", "float64", "deg", "M", "Roll of the fit, eq. 3-13.", _FITTED),
    Column("pitch_deg", "float64", "deg", "M", "Pitch of the fit, eq. 3-14.", _FITTED),
    Column("yaw_deg", "float64", "deg", "M", "Yaw of the fit, eq. 3-15.", _FITTED),
    Column("n_points", "int64", "", "M", "Valid LIDAR points of the measurement."),
    Column("n_segment", "int64", "", "M", "Points after cropping, inside the target segment."),
    Column("n_clusters", "int64", "", "M", "DBSCAN clusters found in the segment."),
    Column("n_cluster", "int64", "", "M", "Points of the largest cluster (the one fitted)."),
    Column("cpd_iter", "int64", "", "", "CPD EM iterations run (-1: no registration)."),
    Column(
        "t_*_s",
        "float64",
        "s",
        "",
        "Run time of one pipeline stage (vision, cloud, dbscan, grid, cpd, stem), JAX "
        "compilation excluded.",
    ),
    Column(
        "t_compile_s",
        "float64",
        "s",
        "",
        "JAX tracing and compilation this measurement triggered (first shapes of a run only).",
    ),
    Column(
        "wall_s_per_measurement",
        "float64",
        "s",
        "",
        "Wall time of the whole run (compilation included) divided by its measurements.",
    ),
    # added by the posterior (estimate with posterior=laplace|emcee)
    *[
        Column(
            f"cp_cov_{ij}",
            "float64",
            "mm^2",
            "cp_cov_frame",
            f"Posterior covariance of the cutting point, entry {ij}.",
            _FITTED,
        )
        for ij in ("xx", "xy", "xz", "yy", "yz", "zz")
    ],
    Column("cp_cov_frame", "string", "", "", "Frame of cp_cov_*/cp_std_*: 'P' or 'M'.", _FITTED),
    *_xyz("cp_std_", "mm", "cp_cov_frame", "Posterior standard deviation", _FITTED),
    Column(
        "p_capture",
        "float64",
        "",
        "",
        "Posterior probability that the true cut lies within the gripper's capture radius.",
        _FITTED,
    ),
    Column("needs_touch_check", "bool", "", "", "Decision: verify by touch before cutting."),
    Column("posterior_status", "string", "", "", "Diagnostics of the posterior ('ok' or why)."),
    # added by the greenhouse scoring
    Column(
        "err_image_mm",
        "float64",
        "mm",
        "image",
        "Image-plane distance of computed and true cut, scaled to mm at the fruit's depth.",
        _FITTED,
    ),
    Column("score_3d", "float64", "points", "M", "Band score of err3d_m_mm (0 if unfitted)."),
    Column("score_image", "float64", "points", "image", "Band score of err_image_mm."),
    Column(
        "template_dist_mm",
        "float64",
        "mm",
        "image",
        "Visual template: image distance of the projected cuts, mm at the fruit's depth.",
        _FITTED,
    ),
    Column(
        "template_axis_deg",
        "float64",
        "deg",
        "image",
        "Visual template: angle between the projected computed and true axes.",
        _FITTED,
    ),
    Column(
        "score_template",
        "float64",
        "points",
        "image",
        "Visual template score (Fig. 3-16 reading: distance bands, axis penalty).",
    ),
    # added by the truth rules (tables with evaluation.truth=nominal or stem.definition=code)
    *_xyz("code_", "mm", "P", "Thesis-code cutting point minus eq. 3-24's", _FITTED),
    *_xyz("true_nom_", "mm", "P", "Eq. 3-25 from the set angles and nominal links", _ALL),
    Column("truth_rule", "string", "", "", "Truth scored against: 'exact' or 'nominal'."),
    Column("stem_definition", "string", "", "", "Cutting point: 'axis' (eq. 3-24) or 'code'."),
)


def describe(name: str) -> Column | None:
    """The :class:`Column` describing ``name`` (exact names first, then patterns), or None."""
    for col in COLUMNS:
        if col.name == name:
            return col
    for col in COLUMNS:
        if any(c in col.name for c in "*?[") and fnmatch.fnmatchcase(name, col.name):
            return col
    return None


def undescribed(columns: Iterable[str]) -> list[str]:
    """The names among ``columns`` that :data:`COLUMNS` does not describe."""
    return [c for c in columns if describe(str(c)) is None]


def schema_markdown() -> str:
    """The schema as a Markdown document (what ``docs/results_schema.md`` holds)."""
    lines = [
        "# The results table",
        "",
        "`results.parquet` / `results.csv`, written by `pepperjax estimate`, `tables`, "
        "`greenhouse` and `sweep`: one row per measurement and CPD method. Frames: `M` "
        "measurement (LIDAR, mm, x forward, z up), `P` angle-test platform (eq. 3-26), `image` "
        "the recognition image. *Filled* names the statuses for which a column has a value "
        "(NaN, -1 or empty otherwise). The Parquet file carries this schema as JSON under the "
        f"metadata key `{SCHEMA_KEY}`.",
        "",
        "Generated from `pepperjax.evaluation.COLUMNS` (`pepperjax.evaluation.schema_markdown()`).",
        "",
        "| column | dtype | unit | frame | filled | meaning |",
        "|---|---|---|---|---|---|",
    ]
    for c in COLUMNS:
        cells = (f"`{c.name}`", c.dtype, c.unit, c.frame, c.filled, c.meaning)
        lines.append("| " + " | ".join(x.replace("|", "\\|") for x in cells) + " |")
    lines += ["", "Statuses (`pepperjax.Status`):", ""]
    lines += [f"- `{s.value}`{' (fitted)' if s.is_fitted else ''}" for s in Status]
    return "\n".join(lines) + "\n"


def write_results(rows: pd.DataFrame, path: str | Path, *, csv: bool = True) -> Path:
    """Write ``rows`` to ``path`` (Parquet, the schema of its columns as metadata) and, with
    ``csv``, beside it as ``.csv``. Raises :class:`InputError` for a column without a
    description."""
    missing = undescribed(rows.columns)
    if missing:
        raise InputError("rows", missing, "columns without a description in the results schema")
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    table = pa.Table.from_pandas(rows, preserve_index=False)
    schema = {c: asdict(describe(c)) for c in rows.columns}
    meta = dict(table.schema.metadata or {})
    meta[SCHEMA_KEY.encode()] = json.dumps(schema).encode()
    pq.write_table(table.replace_schema_metadata(meta), path)
    if csv:
        rows.to_csv(path.with_suffix(".csv"), index=False)
    return path
