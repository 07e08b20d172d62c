"""Greenhouse visual template (Fig. 3-16): bands, the axis penalty, the image geometry, pairs."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from pepperjax import evaluation as ev
from pepperjax.camera import Camera

#: x_C = -y_M, y_C = -z_M, z_C = x_M (the twin's extrinsics rotation), camera 65 mm up.
_R = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


def _meas():
    cam = Camera.thesis()
    return SimpleNamespace(camera=cam, camera_from_lidar=(_R, np.array([0.0, 65.0, 5.0])),
                           image_height_mm=0.0)  # fmt: skip


def test_bands_and_a_wrong_axis_costs_one_band():
    d = [5.0, 15.0, 25.0, 40.0, 60.0, np.nan]
    np.testing.assert_allclose(ev.template_score(d, [0.0] * 6), [1, 0.75, 0.5, 0.25, 0, 0])
    np.testing.assert_allclose(ev.template_score(d, [45.0] * 6), [0.75, 0.5, 0.25, 0, 0, 0])
    # an unknown axis error is no penalty
    assert ev.template_score([5.0], [np.nan])[0] == 1.0


def test_geometry_measures_image_distance_in_mm_at_depth_and_the_axis_angle():
    m = _meas()
    truth = np.array([500.0, 0.0, 0.0])  # 500 mm in front
    up = np.array([0.0, 0.0, 1.0])
    # 12 mm sideways (across the view): 12 mm in the image at that depth
    d, a = ev.template_geometry(truth + np.array([0.0, 12.0, 0.0]), up, truth, up, m)
    assert d == pytest.approx(12.0, rel=0.03) and a == pytest.approx(0.0, abs=0.5)
    # along the camera's line of sight: no image distance (the thesis's eye saw no depth)
    cam = -_R.T @ np.array([0.0, 65.0, 5.0])  # camera centre in M
    ray = (truth - cam) / np.linalg.norm(truth - cam)
    d, _ = ev.template_geometry(truth + 30.0 * ray, up, truth, up, m)
    assert d < 1.5
    # an axis tilted 40 deg sideways in the image plane
    tilt = np.array([0.0, np.sin(np.deg2rad(40.0)), np.cos(np.deg2rad(40.0))])
    _, a = ev.template_geometry(truth, tilt, truth, up, m)
    assert a == pytest.approx(40.0, abs=2.0)
    d, a = ev.template_geometry([np.nan] * 3, up, truth, up, m)
    assert np.isnan(d) and np.isnan(a)


def test_rows_score_unfitted_as_zero_and_pairs_count_like_the_thesis():
    m = _meas()
    truth = SimpleNamespace(cutting_point_mm=np.array([500.0, 0.0, 0.0]),
                            axis=np.array([0.0, 0.0, 1.0]))  # fmt: skip
    m.truth = truth
    up = np.array([0.0, 0.0, 1.0])
    def est(dy):
        return SimpleNamespace(cutting_point=truth.cutting_point_mm + np.array([0.0, dy, 0.0]),
                               axis=up)  # fmt: skip

    rows = pd.DataFrame(dict(
        measurement_id=["a", "a", "b", "b", "c", "c", "d", "d"],
        method=["affine", "rigid"] * 4,
        status=["ok", "ok", "ok", "ok", "ok", "ok", "ok", "fit_failed"],
    ))  # fmt: skip
    ests = [est(2), est(3), est(2), est(25), est(40), est(5), est(80), est(0)]
    out = ev.template_rows(rows, ests, {k: m for k in "abcd"})
    np.testing.assert_allclose(out["score_template"], [1, 1, 1, 0.5, 0.25, 1, 0, 0])
    pairs = ev.method_pairs(out)
    assert pairs == {"both_good": 1, "affine_better": 1, "rigid_better": 1, "both_failed": 1}
    assert sum(ev.THESIS_PAIRS.values()) == 107
    with pytest.raises(Exception, match="estimates"):
        ev.template_rows(rows, ests[:3], {})


def test_summary_and_report_carry_the_template_score(tmp_path):
    rows = pd.DataFrame(dict(
        measurement_id=["a", "a", "b", "b"], method=["affine", "rigid"] * 2,
        occlusion=["I", "I", "II", "II"], status=["ok"] * 4, err3d_m_mm=[5.0, 20.0, 5.0, 5.0],
        score_template=[1.0, 0.5, 1.0, 1.0],
    ))  # fmt: skip
    summary, _ = ev.greenhouse_report(ev.score_rows(rows), tmp_path)
    allrows = summary[summary["occlusion"] == "all"].set_index("method")
    assert allrows.loc["affine", "mean_score_template"] == 1.0
    assert allrows.loc["rigid", "mean_score_template"] == 0.75
    md = (tmp_path / "greenhouse.md").read_text()
    assert "visual template" in md and "| ours | 1 | 1 | 0 | 0 |" in md
