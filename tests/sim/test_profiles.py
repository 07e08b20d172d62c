"""Rig profiles: rig=ideal is the old twin bit for bit; each error source does what it says."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from pepperjax import InputError, cloud, frames, io
from pepperjax.sim import lidar, profiles, rig, scenes
from pepperjax.sim.fruits import Fruit, lab_set
from pepperjax.sim.world import Scene

# From the twin before rig profiles existed (same seed, 1 fruit, alpha/beta in {15, 45}):
# id -> (nansum of ranges, finite ranges, image sum, registration height, truth in P)
_GOLDEN = {
    "at-f00-ap15-bp15": (212307.0, 592, 859049, 340.0, [29.7801, 455.65, -41.7063]),
    "at-f00-ap45-bp15": (239818.0, 652, 895154, 320.0, [81.3607, 426.8847, -33.9987]),
    "at-f00-ap15-bp45": (186025.0, 613, 972371, 320.0, [29.7801, 413.9437, -113.9437]),
    "at-f00-ap45-bp45": (235845.0, 722, 1093553, 300.0, [81.3607, 392.886, -92.886]),
}


@pytest.mark.slow
def test_rig_ideal_reproduces_the_twin_before_profiles(tmp_path):
    scenes.angle_test(tmp_path, seed=3, n_fruits=1, angles_deg=(15, 45), n_jobs=1,
                      progress=False, rig="ideal")  # fmt: skip
    ds = io.open_dataset(tmp_path)
    assert sorted(ds.ids) == sorted(_GOLDEN)
    for m in ds:
        s, n, img, h, cp = _GOLDEN[m.id]
        assert float(np.nansum(m.ranges_mm)) == pytest.approx(s, abs=0.01)
        assert int(np.isfinite(m.ranges_mm).sum()) == n
        assert int(np.asarray(m.image, np.int64).sum()) == img
        assert m.image_height_mm == h
        np.testing.assert_allclose(m.truth.cutting_point_platform_mm, cp, atol=1e-3)
        assert "platform_true" not in m.metadata  # nothing extra recorded for the ideal rig


def test_profiles_know_their_sources():
    assert profiles.IDEAL.is_ideal and not profiles.THESIS.is_ideal
    assert profiles.get_profile("ideal") is profiles.IDEAL
    t = {r["name"]: r for r in profiles.THESIS.table()}
    assert t["scan_offset_mm"]["value"] == 40.0 and "lidar_cor" in t["scan_offset_mm"]["source"]
    assert t["registration_row_px"]["value"] == 360.0
    assert "assumed" in t["platform_rot_deg"]["source"] or "fitted" in t["platform_rot_deg"][
        "source"
    ]
    with pytest.raises(InputError, match="rig"):
        profiles.get_profile("nope")
    with pytest.raises(InputError, match="slice_sd_mm"):
        profiles.IDEAL.with_values(slice_sd_mm=-1.0)
    p = profiles.RigProfile.coerce({"base": "thesis", "slice_sd_mm": 3.0})
    assert p.slice_sd_mm == 3.0 and p.scan_offset_mm == 40.0
    # the sources a rigid motion explains are zeroed for the post-hoc fit
    sim = profiles.THESIS.with_values(platform_offset_mm=(1.0, 2.0, 3.0)).without_rigid_motions()
    assert sim.platform_offset_mm == (0.0, 0.0, 0.0)
    assert sim.slice_sd_mm == profiles.THESIS.slice_sd_mm
    assert profiles.RigProfile.coerce(sim.as_dict()) == sim  # what the dataset cache stores


def test_greenhouse_only_sources_stay_out_of_the_angle_test_key():
    thesis, wide = profiles.THESIS, profiles.THESIS.with_values(greenhouse_scan_sd_mm=5.0)
    opts = profiles.dataset_options
    # the angle test reads none of them; a greenhouse key names one only off its default
    assert opts(wide, scene="angle_test") == opts(thesis, scene="angle_test")
    assert "greenhouse_scan_sd_mm" not in opts(thesis, scene="angle_test")["rig"]
    assert opts(wide)["rig"]["greenhouse_scan_sd_mm"] == 5.0
    assert opts(wide.with_values(greenhouse_scan_sd_mm=0.0))["rig"] == {
        k: v for k, v in opts(wide)["rig"].items() if k != "greenhouse_scan_sd_mm"
    }
    # metadata: the same rule, and a source's text goes with its value
    md = profiles.scene_values(thesis.as_dict(), "angle_test")
    assert "greenhouse_scan_sd_mm" not in md and "greenhouse_scan_sd_mm" not in md["sources"]
    assert set(thesis.as_dict()) - set(md) == {"greenhouse_scan_sd_mm"}
    gh = profiles.scene_values(thesis.as_dict(), "greenhouse")
    assert gh["greenhouse_scan_sd_mm"] == thesis.greenhouse_scan_sd_mm != 0.0
    assert "greenhouse_scan_sd_mm" in gh["sources"]
    with pytest.raises(InputError, match="greenhouse_scan_sd_mm"):
        thesis.with_values(greenhouse_scan_sd_mm=-1.0)


def _fruit_scene(x=400.0) -> Scene:
    f = Fruit(r_tip=10.0, r_top=20.0, length=85.0, t=[x, 0.0, -40.0])
    return Scene.build([f])


_H = np.array([-10.0, 0.0, 10.0])


def _scan(errors, bias=0.0, key=0):
    return np.asarray(lidar.scan_many(_fruit_scene(), _H, key=jax.random.key(key),
                                      errors=errors, bias_mm=bias))  # fmt: skip


def test_range_bias_moves_returns_along_their_beams():
    quiet = lidar.RangeErrors(beam_sd_mm=0.0)
    a, b = _scan(quiet), _scan(quiet, bias=7.0)
    hit = a >= 20
    assert hit.sum() > 30
    np.testing.assert_array_equal(b[hit] - a[hit], 7.0)  # the same beams, 7 mm longer
    np.testing.assert_array_equal(b[~hit], a[~hit])
    # as points: each moves 7 mm along its own beam direction
    ang = lidar.URG04LX.angles_rad
    pa, va = cloud.slices_to_points(lidar.ranges_to_mm(a), ang, _H)
    pb, _ = cloud.slices_to_points(lidar.ranges_to_mm(b), ang, _H)
    d = (np.asarray(pb) - np.asarray(pa))[np.asarray(va)]
    u = np.asarray(lidar.beam_directions())[np.nonzero(hit)[1]]
    np.testing.assert_allclose(d, 7.0 * u, atol=1e-3)


def test_slice_offset_is_common_to_a_slice_and_incidence_bias_grows_at_grazing():
    quiet = lidar.RangeErrors(beam_sd_mm=0.0)
    base = _scan(quiet)
    hit = base >= 20
    sl = _scan(lidar.RangeErrors(beam_sd_mm=0.0, slice_sd_mm=5.0), key=0)
    for i in range(len(_H)):
        d = (sl - base)[i][hit[i]]
        assert np.ptp(d) <= 1.0  # one offset per slice (up to mm rounding)
    inc = _scan(lidar.RangeErrors(beam_sd_mm=0.0, incidence_bias_mm=20.0)) - base
    mid = hit[1]
    cols = np.nonzero(mid)[0]
    d = inc[1][cols]
    assert np.all(d >= 0) and d.max() >= 10  # never shorter; the silhouette's edges get most
    centre = cols[len(cols) // 2]
    assert inc[1][centre] <= 1.0
    assert d[0] > inc[1][centre] and d[-1] > inc[1][centre]


def test_dropout_only_on_oblique_surfaces_and_mixed_pixels_only_at_edges():
    quiet = lidar.RangeErrors(beam_sd_mm=0.0)
    base = _scan(quiet)
    hit = base >= 20
    drop = _scan(lidar.RangeErrors(beam_sd_mm=0.0, dropout_cos=0.5))
    lost = hit & (drop < 20)
    assert lost.any()
    cols = np.nonzero(hit[1])[0]
    centre = cols[len(cols) // 2]
    assert not lost[:, centre - 3 : centre + 4].any()  # facing beams kept
    mixed = _scan(lidar.RangeErrors(beam_sd_mm=0.0, mixed_prob=1.0, background_mm=1000.0))
    new = (mixed >= 20) & ~hit
    changed = hit & (mixed != base)
    assert new.any()
    edge = np.zeros_like(hit)
    edge[:, 1:] |= hit[:, 1:] != hit[:, :-1]
    edge[:, :-1] |= hit[:, 1:] != hit[:, :-1]
    assert np.all(edge[new | changed])  # only beams beside the silhouette
    assert np.all((mixed[new] > 350) & (mixed[new] < 1000))  # between fruit and wall


def test_nominal_vs_true_extrinsics_shift_the_projection_by_the_expected_pixels():
    from pepperjax.camera import Camera, project_points

    prof = profiles.THESIS.with_values(extrinsics_dt_mm=(3.0, 0.0, 0.0))
    nom, true = prof.camera_from_lidar(), prof.camera_from_lidar(true=True)
    np.testing.assert_allclose(nom[1], [9.0, 66.0, 0.0])
    p_m = np.array([[400.0, 9.0, 340.0 + 66.0]])  # on the optical axis of the nominal camera
    c_nom = np.asarray(cloud.to_camera(p_m, nom, 340.0))
    c_true = np.asarray(cloud.to_camera(p_m, true, 340.0))
    np.testing.assert_allclose(c_true - c_nom, [[3.0, 0.0, 0.0]], atol=1e-4)
    cam = Camera.thesis()
    px = np.asarray(project_points(c_true, cam)) - np.asarray(project_points(c_nom, cam))
    assert px[0, 0] == pytest.approx(1331.0 * 3.0 / 400.0, rel=0.01)  # fc dx / z
    assert abs(px[0, 1]) < 0.05


def test_platform_and_mounting_errors_move_the_fruit_not_the_nominal_truth():
    f = lab_set()[1]
    p0 = frames.PlatformParams()
    p1 = p0.misaligned((0.0, 0.0, 1.0), (3.0, -2.0, 5.0))
    g0, i0 = rig.mount_fruit(f, 15, -30, p0)
    g1, i1 = rig.mount_fruit(f, 15, -30, p1)
    # eq. 3-25 (the nominal truth) does not know about the misalignment
    np.testing.assert_allclose(i0["cutting_point_platform"], i1["cutting_point_platform"])
    R = p1.rotation_p_to_m() @ p0.rotation_p_to_m().T  # the rigid motion of the platform
    want = R @ (np.asarray(g0.cutting_point(10.0)) - np.array(p0.base)) + np.array(p1.base)
    np.testing.assert_allclose(g1.cutting_point(10.0), want, atol=1e-3)
    # a fruit slid 4 mm along the link: same axis, tip and cutting point 4 mm further along it
    g2, i2 = rig.mount_fruit(f, 15, -30, p0, mount_shift_mm=4.0)
    np.testing.assert_allclose(g2.axis, g0.axis, atol=1e-6)
    np.testing.assert_allclose(np.asarray(g2.tip) - np.asarray(g0.tip), 4.0 * np.asarray(g0.axis),
                               atol=1e-3)  # fmt: skip
    assert i2["l3"] == i0["l3"]  # the hand-measured l3 does not know
    g3, _ = rig.mount_fruit(f, 0, 0, p0, mount_tilt_deg=(2.0, 0.0))
    ang = np.degrees(np.arccos(np.clip(float(np.dot(g3.axis, [0, 0, 1.0])), -1, 1)))
    assert ang == pytest.approx(2.0, abs=1e-3)
    np.testing.assert_allclose(g3.tip, rig.mount_fruit(f, 0, 0, p0)[0].tip, atol=1e-4)


def test_bell_shapes_are_blockier_and_keep_the_piman_draw():
    piman, bell = lab_set(0), lab_set(0, "bell", 0.2)
    assert [float(f.length) for f in piman] == [float(f.length) for f in lab_set(0, "piman")]
    assert np.mean([float(f.r_tip / f.r_top) for f in bell]) > np.mean(
        [float(f.r_tip / f.r_top) for f in piman]
    ) + 0.1
    assert all(float(f.lobe4) >= 0.06 for f in bell)

