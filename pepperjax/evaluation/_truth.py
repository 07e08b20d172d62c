"""Truth rules of the angle test: which "true" cutting point and which cutting-point definition.

Two choices change Table 3-2 without touching the estimator:

* ``truth``: ``"exact"`` scores against the fruit's own cutting point (known to the simulator),
  carried into frame P with the nominal platform; ``"nominal"`` scores against eq. 3-25 from the
  *set* angles and the hand-measured links, with the estimate carried by eq. 3-26 with the
  nominal constants: what the thesis could compute (§3.3.3). On a rig without mounting errors
  the two agree.
* ``stem``: ``"axis"`` is eq. 3-24 (the cutting point on the fruit axis, ``i_z = sc r_top`` in the
  thesis's model frame, which has the axis at depth ``r_top``); ``"code"`` is the thesis code's
  ``stem base = [0, -(s h + delta), 0]`` (Appendix A), at depth 0 of that model frame: the
  model's front line, ``r_top`` (scaled and deformed by the fit) in front of the axis. In frame F
  that is the eq. 3-24 point moved by ``-A (r_top e_x)``, with ``A = s R`` (rigid) or ``B``
  (affine) of the fit (the thesis code's affine ``Transform.R`` is ``B`` with ``s = 1``).

:func:`rule_columns` takes the two extra vectors per estimate (the offset of the code's point,
the nominal truth) into frame P; :func:`apply_rules` recomputes the error columns of a results
table from them.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
import pandas as pd

from .. import frames
from .._errors import InputError

__all__ = [
    "STEM_DEFINITIONS",
    "TRUTH_RULES",
    "apply_rules",
    "check_stem_model",
    "code_offset",
    "nominal_truth_platform",
    "resolve_rules",
    "rule_columns",
    "with_rules",
]

TRUTH_RULES = ("exact", "nominal")
STEM_DEFINITIONS = ("axis", "code")


def code_offset(result: Any, model: Any) -> np.ndarray:
    """The thesis code's cutting point minus eq. 3-24's, in M: ``-A (r_top e_x)`` (mm).

    ``result`` has ``method`` and ``R, s`` (rigid) or ``B`` (affine); ``model`` a ``r_top``
    (the truncated cone of the thesis; other models: their largest radius at the top).
    """
    method = str(getattr(result, "method", ""))
    if method == "rigid":
        A = float(np.asarray(result.s)) * np.asarray(result.R, float)
    elif method == "affine":
        A = np.asarray(result.B, float)
    else:
        raise InputError("result.method", method, "expected rigid or affine")
    r_top = float(np.asarray(getattr(model, "r_top", getattr(model, "radius", np.nan))))
    return -A @ np.array([r_top, 0.0, 0.0])


def nominal_truth_platform(measurement: Any) -> np.ndarray | None:
    """Eq. 3-25 from the set angles and nominal links (P, mm), as stored by the rig or the
    simulator (``truth.extra["cutting_point_platform_eq_3_25_mm"]``); None without it."""
    truth = getattr(measurement, "truth", None)
    extra = dict(getattr(truth, "extra", None) or {})
    v = extra.get("cutting_point_platform_eq_3_25_mm")
    return None if v is None else np.asarray(v, float).reshape(3)


def _rotation(measurement: Any) -> np.ndarray | None:
    md = dict(getattr(measurement, "metadata", None) or {})
    if "platform" not in md:
        return None
    return frames.PlatformParams.coerce(md["platform"]).rotation_p_to_m()


def rule_columns(
    estimates: Iterable[Any], measurements: Mapping[str, Any], model: Any
) -> pd.DataFrame:
    """Per estimate: the code-definition offset and the nominal truth, both in nominal P.

    Returns ``measurement_id, method, code_x, code_y, code_z, true_nom_x, true_nom_y,
    true_nom_z`` (NaN where not fitted or not an angle test).
    """
    recs = []
    for est in estimates:
        m = measurements[est.measurement_id]
        R = _rotation(m)
        off = np.full(3, np.nan)
        if R is not None and getattr(est, "result", None) is not None and est.fitted:
            off = code_offset(est.result, model) @ R  # a vector: rotation only
        nom = nominal_truth_platform(m)
        nom = np.full(3, np.nan) if nom is None else nom
        recs.append(
            dict(
                measurement_id=est.measurement_id,
                method=est.method,
                **{f"code_{a}": float(v) for a, v in zip("xyz", off, strict=True)},
                **{f"true_nom_{a}": float(v) for a, v in zip("xyz", nom, strict=True)},
            )
        )
    return pd.DataFrame(recs)


def apply_rules(rows: pd.DataFrame, *, truth: str = "exact", stem: str = "axis") -> pd.DataFrame:
    """Results rows with ``ex_mm, ey_mm, ez_mm, total_mm`` (and ``cp_*``, ``true_*``) under the
    rules. ``rows`` needs ``cp_x.. true_x..`` and, for non-default rules, the columns of
    :func:`rule_columns` (merged on ``measurement_id, method``). ``exact`` + ``axis`` returns
    the rows unchanged."""
    if truth not in TRUTH_RULES:
        raise InputError("evaluation.truth", truth, f"expected one of {TRUTH_RULES}")
    if stem not in STEM_DEFINITIONS:
        raise InputError("stem.definition", stem, f"expected one of {STEM_DEFINITIONS}")
    if truth == "exact" and stem == "axis":
        return rows
    need = [f"code_{a}" for a in "xyz"] if stem == "code" else []
    need += [f"true_nom_{a}" for a in "xyz"] if truth == "nominal" else []
    missing = [c for c in need if c not in rows.columns]
    if missing:
        raise InputError("rows", list(rows.columns), f"missing rule columns {missing}")
    r = rows.copy()
    cp = r[[f"cp_{a}" for a in "xyz"]].to_numpy(float)
    tr = r[[f"true_{a}" for a in "xyz"]].to_numpy(float)
    if stem == "code":
        cp = cp + r[[f"code_{a}" for a in "xyz"]].to_numpy(float)
    if truth == "nominal":
        nom = r[[f"true_nom_{a}" for a in "xyz"]].to_numpy(float)
        tr = np.where(np.isfinite(nom), nom, tr)
    e = np.abs(cp - tr)
    for i, a in enumerate("xyz"):
        r[f"cp_{a}"] = cp[:, i]
        r[f"true_{a}"] = tr[:, i]
        r[f"e{a}_mm"] = e[:, i]
    r["total_mm"] = np.sqrt((e**2).sum(axis=1))
    r["truth_rule"] = truth
    r["stem_definition"] = stem
    return r


def with_rules(
    rows: pd.DataFrame,
    estimates: Iterable[Any],
    measurements: Mapping[str, Any],
    model: Any,
    truth: str = "exact",
    stem: str = "axis",
) -> pd.DataFrame:
    """:func:`apply_rules` on a results table, computing the :func:`rule_columns` it needs.

    ``stem="code"`` needs a model with a top radius (``r_top``, the thesis's cone, or
    ``radius``); any other model is refused rather than scored as NaN."""
    if truth == "exact" and stem == "axis":
        return apply_rules(rows, truth=truth, stem=stem)
    check_stem_model(stem, model)
    rc = rule_columns(estimates, measurements, model)
    merged = rows.merge(rc, on=["measurement_id", "method"], how="left")
    return apply_rules(merged, truth=truth, stem=stem)


def check_stem_model(stem: str, model: Any) -> None:
    """Raise :class:`InputError` when ``stem="code"`` meets a model without a top radius
    (``r_top``, the thesis's cone, or ``radius``): its cutting point is not defined there."""
    if stem == "code" and not any(hasattr(model, k) for k in ("r_top", "radius")):
        why = (f"the thesis code's cutting point needs a model with r_top (model=cone); "
               f"{type(model).__name__} has none: use stem.definition=axis")  # fmt: skip
        raise InputError("stem.definition", stem, why)


def resolve_rules(truth: str | None, stem: str | None, rig: Any = None) -> tuple[str, str]:
    """``(truth, stem)`` of a run: the configured ones, or (None) the rig profile's defaults
    (``exact``, ``axis`` without a profile)."""
    t = truth if truth is not None else getattr(rig, "truth", "exact")
    s = stem if stem is not None else getattr(rig, "stem_definition", "axis")
    if t not in TRUTH_RULES:
        raise InputError("evaluation.truth", t, f"expected one of {TRUTH_RULES}")
    if s not in STEM_DEFINITIONS:
        raise InputError("stem.definition", s, f"expected one of {STEM_DEFINITIONS}")
    return str(t), str(s)
