"""Evaluation: angle-test errors and tables (§3.3.3), greenhouse scores, comparisons.

Runs a dataset through the pipeline into the ``results`` table (:func:`estimate_dataset`, one row
per measurement and method, columns documented in :data:`COLUMNS`) and works on that table:
the angle test's tables, greenhouse scores, sweep reports. Figures live in
:mod:`pepperjax.evaluation.figures` (matplotlib, imported on use).
"""

from ._angle_tables import (
    AXES,
    JOURNAL_BY_INCLINATION_MM,
    JOURNAL_PER_POSITION,
    THESIS_UP_TO_30_PCT,
    axis_errors,
    error_by_inclination,
    inclination_deg,
    per_measurement_frequency,
    per_position_counts,
    subset_frequency,
    table_3_2,
    table_3_3,
    thesis_table,
)
from ._compare import compare_table_3_2, compare_table_3_3, largest_differences, to_markdown
from ._greenhouse import (
    DEFAULT_BANDS,
    dbscan_failures,
    greenhouse_summary,
    score_distance,
    score_rows,
)
from ._platform import platform_point
from ._report import (
    THESIS_GREENHOUSE,
    collect_sweep,
    greenhouse_report,
    image_errors,
    write_angle_test_tables,
)
from ._rows import DatasetRun, estimate_dataset, estimate_rows, summarize
from ._schema import COLUMNS, Column, describe, schema_markdown, undescribed, write_results
from ._template import (
    TEMPLATE_AXIS_TOLERANCE_DEG,
    TEMPLATE_BANDS,
    THESIS_PAIRS,
    method_pairs,
    template_geometry,
    template_rows,
    template_score,
)
from ._truth import apply_rules, check_stem_model, resolve_rules, with_rules

__all__ = [
    "AXES",
    "COLUMNS",
    "DEFAULT_BANDS",
    "JOURNAL_BY_INCLINATION_MM",
    "JOURNAL_PER_POSITION",
    "TEMPLATE_AXIS_TOLERANCE_DEG",
    "TEMPLATE_BANDS",
    "THESIS_GREENHOUSE",
    "THESIS_PAIRS",
    "THESIS_UP_TO_30_PCT",
    "Column",
    "DatasetRun",
    "apply_rules",
    "axis_errors",
    "check_stem_model",
    "collect_sweep",
    "compare_table_3_2",
    "compare_table_3_3",
    "dbscan_failures",
    "describe",
    "error_by_inclination",
    "estimate_dataset",
    "estimate_rows",
    "greenhouse_report",
    "greenhouse_summary",
    "image_errors",
    "inclination_deg",
    "largest_differences",
    "method_pairs",
    "per_measurement_frequency",
    "per_position_counts",
    "platform_point",
    "resolve_rules",
    "schema_markdown",
    "score_distance",
    "score_rows",
    "subset_frequency",
    "summarize",
    "table_3_2",
    "table_3_3",
    "template_geometry",
    "template_rows",
    "template_score",
    "thesis_table",
    "to_markdown",
    "undescribed",
    "with_rules",
    "write_angle_test_tables",
    "write_results",
]


def __getattr__(name: str):
    if name == "figures":  # matplotlib only when figures are asked for
        import importlib

        return importlib.import_module(".figures", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
