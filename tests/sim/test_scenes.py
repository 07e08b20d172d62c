"""Prototype II protocol on simulated scenes; determinism; a tiny greenhouse set."""

from __future__ import annotations

import json
import warnings

import jax
import numpy as np
import pytest

from pepperjax import InputError, io
from pepperjax.camera import Camera
from pepperjax.sim import rig, scenes
from pepperjax.sim.fruits import lab_set
from pepperjax.sim.world import Scene


def test_occlusion_types():
    assert [scenes.occlusion_type(f) for f in (0.0, 0.04, 0.1, 0.3, 0.6, 1.0)] == [
        "I", "I", "II", "III", "IV", "IV",
    ]  # fmt: skip


def test_protocol_registers_and_slices_around_the_fruit():
    cam = Camera.thesis().scaled(0.125)
    f, info = rig.mount_fruit(lab_set()[1], 15, -30)
    # the angle test's scene (fruit + peduncle + platform links): shares compiled programs
    scene = Scene.build([f], stems=scenes._platform_links(info["joints_M"], np.asarray(f.tip)))
    cz = float((f.tip + 0.5 * f.length * f.axis)[2])
    res = scenes.measure(scene, 0, key=jax.random.key(0), camera=cam, centre_z_mm=cz)
    assert res is not None
    H = res["image_height_mm"]
    assert H % 10 == 0
    cy = res["centroid_px"][1]
    # within the window, or the closest of the frames that straddle it
    assert abs(cy - float(cam.cc[1])) <= 30 * 0.125 + 6
    np.testing.assert_allclose(res["heights_mm"], H + 65 + np.arange(-50, 51, 2))
    assert res["raw"].shape == (51, 682)
    hs = [h for h, _ in res["frames"]]
    assert all(h < H for h in hs) and np.allclose(np.diff([*hs, H]), 10)
    # the LIDAR sees the fruit in the slices through it
    r = res["raw"]
    assert ((r >= 20) & (r < 700)).sum() > 100


def test_a_scan_shift_moves_the_slices_not_the_registration():
    cam = Camera.thesis().scaled(0.125)
    f, info = rig.mount_fruit(lab_set()[1], 15, -30)
    scene = Scene.build([f], stems=scenes._platform_links(info["joints_M"], np.asarray(f.tip)))
    cz = float((f.tip + 0.5 * f.length * f.axis)[2])
    kw = dict(key=jax.random.key(0), camera=cam, centre_z_mm=cz)
    a = scenes.measure(scene, 0, **kw)
    b = scenes.measure(scene, 0, scan_shift_mm=-7.5, **kw)
    assert a["image_height_mm"] == b["image_height_mm"]
    np.testing.assert_array_equal(a["image"], b["image"])
    np.testing.assert_allclose(b["heights_mm"], a["heights_mm"] - 7.5)


def test_angle_test_is_deterministic_and_complete(tmp_path):
    kw = dict(seed=3, n_fruits=1, angles_deg=(0, 45), camera_scale=0.125, n_jobs=1,
              progress=False)  # fmt: skip
    s1 = scenes.angle_test(tmp_path / "a", **kw)
    assert scenes.angle_test(tmp_path / "b", **kw)["n_written"] == 4
    assert s1["n_written"] == 4 and s1["n_failed"] == 0
    sha = [
        sorted(
            json.loads(ln)["sha256"] for ln in (tmp_path / d / io.MANIFEST).read_text().splitlines()
        )
        for d in "ab"
    ]
    assert sha[0] == sha[1]
    ds = io.open_dataset(tmp_path / "a")
    m = ds.get("at-f00-ap45-bp00")
    assert m.metadata["alpha_deg"] == 45 and m.metadata["beta_deg"] == 0
    assert m.truth is not None and m.truth.cutting_point_platform_mm is not None
    np.testing.assert_allclose(
        m.truth.cutting_point_platform_mm,
        rig.platform_from_measurement(m.truth.cutting_point_mm[None], 0.0,
                                      m.metadata["platform"])[0],
        atol=1e-3,
    )  # fmt: skip
    with pytest.raises(InputError, match="angles_deg"):
        scenes.angle_test(tmp_path / "c", angles_deg=(100,), n_jobs=1)


def test_greenhouse_tiny(tmp_path):
    with warnings.catch_warnings():
        s = scenes.greenhouse(tmp_path, seed=1, n_fruits=2, camera_scale=0.125,
                              type_weights=(0, 0, 0, 1), n_jobs=1, progress=False)  # fmt: skip
    assert s["n_written"] == 2, s
    ds = io.open_dataset(tmp_path)
    for m in ds:
        md = m.metadata
        assert md["scenario"] == "greenhouse" and md["occlusion_intended"] == "IV"
        assert md["occlusion"] in scenes.OCCLUSION_TYPES
        assert md["occlusion_fraction"] > 0.2
        assert m.ranges_mm.shape == (51, 682) and m.truth.cutting_point_platform_mm is None
