"""The pose-estimation pipeline on simulated measurements: accuracy, statuses, batch == loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pepperjax import InputError, io, pipeline
from pepperjax.evaluation import platform_point
from pepperjax.pipeline import CloudParams, CPDParams, PipelineConfig

CFG = PipelineConfig(grid=30)


@pytest.fixture(scope="module")
def dataset(tiny_angle_test):
    return io.open_dataset(tiny_angle_test)


@pytest.fixture(scope="module")
def upright(dataset):
    """The measurement at alpha = beta = 0."""
    (mid,) = [i for i in dataset.ids if "ap00-bp00" in i]
    return dataset.get(mid)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["rigid", "affine"])
def test_recovers_cutting_point_within_10mm_up_to_15deg(dataset, method):
    """Un-occluded simulated fruits at <= 15 deg: cutting point within 10 mm."""
    errors = []
    for m in dataset:
        est = pipeline.estimate(m, CFG, method)
        assert est.status == "ok", (m.id, est.status, est.reason)
        errors.append(np.linalg.norm(est.cutting_point - m.truth.cutting_point_mm))
        # the platform frame (eq. 3-26) preserves distances
        d_p = np.linalg.norm(
            platform_point(est.cutting_point, m) - m.truth.cutting_point_platform_mm
        )
        assert d_p == pytest.approx(errors[-1], abs=1e-3)
        assert set(est.timings_s) >= {"vision", "cloud", "dbscan", "grid", "cpd", "stem"}
        assert est.n_points >= est.n_cropped >= est.n_segment >= est.n_cluster > 100
    assert max(errors) < 10.0, errors


def test_no_points_when_the_scan_is_empty(upright):
    empty = dataclasses.replace(upright, ranges_mm=np.full_like(upright.ranges_mm, np.nan))
    est = pipeline.estimate(empty, CFG)
    assert est.status == "no_points"
    assert "LIDAR points" in est.reason and est.cutting_point is None


def test_no_target_on_a_dark_image(upright):
    dark = dataclasses.replace(upright, image=np.zeros_like(upright.image))
    est = pipeline.estimate(dark, CFG)
    assert est.status == "no_target" and est.cutting_point is None


def test_split_cluster_is_flagged_but_fitted(upright):
    """Remove a band of slices through the middle: DBSCAN sees two pieces of the fruit."""
    r = upright.ranges_mm.copy()
    s = r.shape[0]
    r[s // 2 - 4 : s // 2 + 4] = np.nan  # 16 mm gap > eps = 10 mm
    est = pipeline.estimate(dataclasses.replace(upright, ranges_mm=r), CFG)
    assert est.status == "dbscan_split", est.reason
    assert est.n_clusters >= 2 and est.cutting_point is not None


def test_merged_cluster_is_flagged(upright):
    narrow = dataclasses.replace(CFG, cloud=CloudParams(merged_width_mm=10.0))
    est = pipeline.estimate(upright, narrow)
    assert est.status == "dbscan_merged" and est.fitted


def test_one_bad_measurement_does_not_stop_a_batch(dataset, upright):
    broken = dataclasses.replace(upright, id="broken", image=np.zeros((4, 4, 3), np.uint8))
    ms = [broken, *list(dataset)[:2]]
    out = pipeline.estimate_batch(ms, CFG, ["rigid"])
    assert [e.measurement_id for e in out] == ["broken", *[m.id for m in ms[1:]]]
    assert out[0].status in ("no_target", "error") and out[0].reason
    assert all(e.status == "ok" for e in out[1:])


def test_each_method_starts_from_the_prepared_measurement(upright, monkeypatch):
    """The second method's estimate does not carry the first one's fit or stage timings."""
    seen, register_one = [], pipeline._register_one

    def spy(prep, cfg):
        seen.append((prep.estimate.method, prep.estimate.result, set(prep.estimate.timings_s)))
        return register_one(prep, cfg)

    monkeypatch.setattr(pipeline, "_register_one", spy)
    out = pipeline.estimate_batch([upright], CFG, ["affine", "rigid"])
    assert [s[0] for s in seen] == ["affine", "rigid"] and all(e.status == "ok" for e in out)
    assert seen[1][1] is None and seen[1][2] == seen[0][2]  # no "cpd", "stem", "compile"
    assert "cpd" not in seen[0][2]


@pytest.mark.slow
def test_batch_equals_loop(dataset):
    ms = list(dataset)
    batch = pipeline.estimate_batch(ms, CFG, ["affine", "rigid"], batch_size=3)
    assert [(e.measurement_id, e.method) for e in batch] == [
        (m.id, k) for m in ms for k in ("affine", "rigid")
    ]
    for e in batch:
        one = pipeline.estimate(dataset.get(e.measurement_id), CFG, e.method)
        assert e.status == one.status
        np.testing.assert_allclose(e.cutting_point, one.cutting_point, atol=0.05)


def test_config_errors_name_the_field():
    with pytest.raises(InputError, match=r"cpd\.method"):
        PipelineConfig(cpd=CPDParams(method="nonrigid"))
    with pytest.raises(InputError, match="grid"):
        PipelineConfig(grid=2)
    with pytest.raises(InputError, match=r"cloud\.dbscan\.eps"):
        PipelineConfig(cloud=CloudParams(eps_mm=0.0))


def test_coarse_to_fine_option_is_exact_off_and_close_on(upright):
    # defaults are exact EM (the same call as before the option); stride 1 resumes EM exactly;
    # a strided coarse stage is an approximation that must land near the exact fit
    base = pipeline.estimate(upright, CFG, "rigid")
    one = dataclasses.replace(CFG, cpd=CPDParams(method="rigid", coarse_stride=1, coarse_iter=10))
    assert not one.cpd.coarse_to_fine
    np.testing.assert_array_equal(pipeline.estimate(upright, one, "rigid").cutting_point,
                                  base.cutting_point)  # fmt: skip
    c2f = dataclasses.replace(CFG, cpd=CPDParams(method="rigid", coarse_stride=2, coarse_iter=15))
    est = pipeline.estimate(upright, c2f, "rigid")
    assert est.status == base.status, est.error_trace
    assert int(est.result.n_iter) > 15
    assert 0 < np.linalg.norm(np.subtract(est.cutting_point, base.cutting_point)) < 1.0
    with pytest.raises(InputError, match="batch_size"):
        pipeline.estimate_batch([upright], c2f, ["rigid"], batch_size=2)
    with pytest.raises(InputError, match="coarse_stride"):
        CPDParams(coarse_stride=0)


def test_scene_checks_see_a_fit_moved_off_the_fruit(upright):
    """The fitted model of an unoccluded fruit sits on what the LIDAR and the camera saw; the same
    model moved 60 mm sideways sits where the LIDAR saw through and covers little of the segment."""
    import equinox as eqx

    from pepperjax import vision

    est = pipeline.estimate(upright, CFG)
    assert est.free_top < 0.2 and est.seg_cover > 0.7, (est.free_top, est.seg_cover)
    fit = est.result.transform
    moved = eqx.tree_at(lambda T: T.t, fit, fit.t + np.array([0.0, 60.0, 0.0], np.float32))
    centroid = pipeline.registered_centroid(upright)
    mask = vision.select_target(upright.image, upright.camera, registered_px=centroid).mask
    free, cover = pipeline.scene_checks(moved, CFG.model, upright, mask)
    assert free > 0.5 and cover < 0.3, (free, cover)


def test_scene_checks_off_leaves_nan_and_the_fit_unchanged(upright):
    """Turning the scene checks off (runs without a posterior) changes only the two checks."""
    from dataclasses import replace

    on = pipeline.estimate(upright, CFG)
    off = pipeline.estimate(upright, replace(CFG, scene_checks=False))
    assert np.isfinite(on.free_top) and np.isfinite(on.seg_cover)
    assert np.isnan(off.free_top) and np.isnan(off.seg_cover)
    assert off.status == on.status
    np.testing.assert_array_equal(off.cutting_point, on.cutting_point)
