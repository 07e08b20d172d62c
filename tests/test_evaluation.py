"""Angle-test tables, counting rules and greenhouse scores on hand-made result rows."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pepperjax import InputError
from pepperjax import evaluation as ev


def _rows(errors: dict[tuple[str, float, float], list[tuple[float, float, float]]], status=None):
    recs = []
    for (method, beta, alpha), errs in errors.items():
        for i, (ex, ey, ez) in enumerate(errs):
            recs.append(
                {
                    "measurement_id": f"{method}-{beta}-{alpha}-{i}",
                    "method": method,
                    "alpha_deg": alpha,
                    "beta_deg": beta,
                    "status": "ok",
                    "ex_mm": ex,
                    "ey_mm": ey,
                    "ez_mm": ez,
                    "total_mm": float(np.sqrt(ex * ex + ey * ey + ez * ez)),
                }
            )
    df = pd.DataFrame(recs)
    if status:
        for idx, st in status.items():
            df.loc[idx, "status"] = st
    return df


def test_axis_errors_total_is_norm():
    e = ev.axis_errors(np.array([[1.0, 2.0, 3.0]]), np.array([[4.0, -2.0, 3.0]]))
    np.testing.assert_allclose(e, [[3.0, 4.0, 0.0, 5.0]])
    with pytest.raises(InputError, match="computed"):
        ev.axis_errors(np.zeros((2, 2)), np.zeros((2, 2)))


def test_table_3_2_mean_std_by_hand():
    rows = _rows(
        {
            ("affine", -45.0, 0.0): [(3.0, 0.0, 4.0), (6.0, 0.0, 8.0)],
            ("rigid", -45.0, 0.0): [(1.0, 1.0, 1.0), (1.0, 1.0, 1.0), (4.0, 1.0, 1.0)],
        }
    )
    t = ev.table_3_2(rows)
    assert list(t.columns[:2]) == ["rot_beta_deg", "rot_alpha_deg"]
    (r,) = t.to_dict(orient="records")
    assert r["aff_total_mean"] == pytest.approx(7.5)
    assert r["aff_total_std"] == pytest.approx(np.std([5.0, 10.0], ddof=1))
    assert r["rig_ex_mean"] == pytest.approx(2.0)
    assert r["rig_ex_std"] == pytest.approx(np.std([1, 1, 4], ddof=1))
    assert r["rig_n"] == 3
    # thesis columns are all present
    th = ev.thesis_table("3-2")
    assert set(th.columns) <= set(t.columns)


def test_unfitted_measurements_are_misses_per_measurement_but_not_in_means():
    rows = _rows(
        {("affine", 0.0, 0.0): [(1.0, 1.0, 1.0), (1.0, 1.0, 1.0)]}, status={1: "no_points"}
    )
    t33 = ev.table_3_3(rows, limits=(25,))
    assert t33.loc[0, "aff_total_pct"] == pytest.approx(50.0)
    t32 = ev.table_3_2(rows)
    assert t32.loc[0, "aff_n"] == 1


def test_per_position_counting_differs_from_per_measurement():
    # one position, errors 10 and 30: per measurement 50 % < 25; per position mean 20 < 25 -> 1/1
    rows = _rows({("rigid", 15.0, 15.0): [(10.0, 0.0, 0.0), (30.0, 0.0, 0.0)]})
    pos = ev.per_position_counts(rows, limits=(25, 15))
    assert pos.set_index("limit_mm").loc[25, "positions_within"] == 1
    assert pos.set_index("limit_mm").loc[15, "positions_within"] == 0
    assert ev.table_3_3(rows, limits=(25,)).loc[0, "rig_total_pct"] == pytest.approx(50.0)


def test_subset_and_inclination():
    rows = _rows(
        {
            ("affine", 45.0, 0.0): [(40.0, 0.0, 0.0)],
            ("affine", 15.0, -30.0): [(5.0, 0.0, 0.0)],
        }
    )
    sub = ev.subset_frequency(rows, max_inclination_deg=30.0, limits=(25,))
    assert sub.loc[0, "aff_total_pct"] == pytest.approx(100.0)
    inc = ev.error_by_inclination(rows)
    assert sorted(inc["inclination_deg"]) == [30.0, 45.0]
    np.testing.assert_allclose(
        ev.inclination_deg([30.0], [40.0], rule="tilt"),
        np.degrees(np.arccos(np.cos(np.radians(30)) * np.cos(np.radians(40)))),
    )


def test_thesis_tables_shipped():
    assert len(ev.thesis_table("3-2")) == 49
    t33 = ev.thesis_table("3-3")
    assert t33.loc[t33.limit_mm == 25, "aff_total_pct"].item() == pytest.approx(77.6)
    with pytest.raises(InputError):
        ev.thesis_table("9-9")


def test_score_bands_and_greenhouse_summary():
    np.testing.assert_allclose(
        ev.score_distance(np.array([0.0, 15.0, 15.1, 29.0, 44.0, 46.0, np.nan])),
        [1.0, 1.0, 0.75, 0.5, 0.25, 0.0, 0.0],
    )
    rows = pd.DataFrame(
        {
            "method": ["affine"] * 3,
            "status": ["ok", "dbscan_split", "no_target"],
            "err3d_m_mm": [5.0, 25.0, np.nan],
            "occlusion": ["I", "II", "II"],
        }
    )
    s = ev.greenhouse_summary(ev.score_rows(rows))
    allrow = s[(s.method == "affine") & (s.occlusion == "all")].iloc[0]
    assert allrow["mean_score_3d"] == pytest.approx(0.5)
    assert allrow["mean_score_3d_no_dbscan_fail"] == pytest.approx(0.5)
    assert allrow["acceptable"] == 2
    f = ev.dbscan_failures(rows)
    assert f.loc[0, "fruit_split"] == 1 and f.loc[0, "fruits_merged"] == 0


def test_markdown_and_comparison():
    ours = ev.thesis_table("3-2").copy()
    ours["aff_total_mean"] += 1.0
    d = ev.largest_differences(ours, ev.thesis_table("3-2"), k=3)
    assert np.allclose(d["diff"].abs(), 1.0)
    md = ev.to_markdown(ev.compare_table_3_3(ev.thesis_table("3-3"), ev.thesis_table("3-3")))
    assert md.startswith("| limit_mm") and "77.6" in md
