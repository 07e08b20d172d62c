"""The twin's faster paths give bit-identical outputs.

* Ray casting: only the rays that may enter a bound are marched, packed into fixed blocks in
  Morton order; the previous code sorted all rays into blocks of 65536 and un-sorted them, each
  as one compiled call. Both are compared here at the same chunk shape (programs of other chunk
  shapes may round differently: measured ~1 ulp of ``t`` on ~1 % of the rays), against the old
  steps done op by op in NumPy around the same compiled marcher. Both tests use one scene layout
  and the default block and chunk (8192, 512), so they share the compiled marcher.
* ``metadata.yaml``: libyaml's emitter writes the same text as ``yaml.safe_dump``.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from pepperjax.sim import world
from pepperjax.sim.fruits import Fruit
from pepperjax.sim.world import Capsule, Hit, Leaf, Scene


@pytest.fixture(scope="module")
def scene_and_rays():
    fruit = Fruit(length=80.0, r_tip=15.0, r_top=20.0).with_pose(np.eye(3), np.array([300.0, 0, 0]))
    leaf = Leaf(np.array([280.0, 30.0, 60.0]), np.eye(3)[:, [1, 2, 0]], 35.0, 25.0)
    scene = Scene.build([fruit], [leaf], [Capsule([300, 0, 80], [300, 0, 200], 4.0)])
    rng = np.random.default_rng(0)
    # a camera-like fan from one origin (most rays miss): more rays than one block of 8192
    n = 30000
    target = np.array([300.0, 0.0, 40.0]) + rng.uniform(-90, 90, (n, 3))
    o = np.zeros((n, 3))
    d = target / np.linalg.norm(target, axis=1, keepdims=True)
    return scene, o.astype(np.float32), d.astype(np.float32)


def _same(a, b):
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(np.asarray(x), np.asarray(y), equal_nan=True)


def _op_by_op(scene, o, d, blk, chunk, max_dist=1500.0):
    """The previous sorted-block path step by step in NumPy around the same compiled marcher."""
    args = (jnp.float32(max_dist), 96, 0.01, (2, 4, 2))
    perm = np.argsort(np.asarray(world._morton_code(jnp.asarray(o), jnp.asarray(d))), kind="stable")
    os_, ds = o[perm], d[perm]
    n = len(o)
    pad = -n % blk
    os_ = np.concatenate([os_, np.full((pad, 3), 1e7, np.float32)])
    ds = np.concatenate([ds, np.tile(np.array([[0, 0, 1.0]], np.float32), (pad, 1))])
    parts = [world._raycast(scene, jnp.asarray(os_[i:i + blk]), jnp.asarray(ds[i:i + blk]),
                            *args, chunk) for i in range(0, n + pad, blk)]
    inv = np.argsort(perm)
    return Hit(*(np.concatenate([np.asarray(p[k]) for p in parts])[:n][inv] for k in range(5)))


def test_packed_rays_identical_to_sorted_blocks(scene_and_rays):
    scene, o, d = scene_and_rays
    ref = _op_by_op(scene, o, d, 8192, 512)
    assert int(np.asarray(ref.hit).sum()) > 3000  # 10 % of the rays, as before
    packed = scene.raycast(o, d)  # the default block (8192) and chunk (512)
    assert int(np.asarray(world._may_hit(scene, o, d, 1500.0)).sum()) > 8192  # > 1 packed block
    _same(ref, packed)


def test_camera_frame_identical_to_the_previous_blocks():
    """A camera frame (most rays miss every bound) and a ray fan from behind the scene: the
    packed cast at the default block equals the previous default (blocks of 65536, chunk 512)."""
    from pepperjax.camera import Camera
    from pepperjax.sim import camera as sim_camera
    from pepperjax.sim.scenes import DEFAULT_CAMERA_FROM_LIDAR

    fruit = Fruit(length=80.0, r_tip=15.0, r_top=20.0).with_pose(np.eye(3), np.array([400.0, 0, 0]))
    leaf = Leaf(np.array([360.0, 25.0, 50.0]), np.eye(3)[:, [1, 2, 0]], 35.0, 25.0)
    scene = Scene.build([fruit], [leaf], [Capsule([420, 0, 80], [420, 0, 400], 4.0)])
    cam = Camera.thesis().scaled(0.1)
    rays_c, _ = sim_camera.camera_rays(cam)
    R_mc, o = sim_camera.camera_pose(-25.0, DEFAULT_CAMERA_FROM_LIDAR)
    d = np.asarray(rays_c @ R_mc.T, np.float32)
    o = np.broadcast_to(np.asarray(o, np.float32), d.shape).copy()
    ref = _op_by_op(scene, o, d, 65536, 512, max_dist=3000.0)
    n_hit = int(np.asarray(ref.hit).sum())
    assert 200 < n_hit < len(d) // 2
    _same(ref, scene.raycast(o, d, max_dist_mm=3000.0))
    assert set(np.asarray(ref.kind)[np.asarray(ref.hit)].tolist()) >= {1, 2, 3}


def test_bag_metadata_yaml_identical_to_safe_dump():
    import yaml

    from pepperjax.io import _bag

    if not hasattr(yaml, "CSafeDumper"):
        pytest.skip("PyYAML without libyaml: the pure-Python emitter is used")
    rng = np.random.default_rng(1)
    files = []
    for i in range(60):
        start = int(1_700_000_000_000_000_000 + i * 60_000_000_000 + rng.integers(1e9))
        n_img = int(rng.integers(9))
        topics = {"/camera/image/compressed": ["sensor_msgs/msg/CompressedImage", n_img],
                  "/scan": ["sensor_msgs/msg/LaserScan", 51], "/tf": ["tf2_msgs/msg/TFMessage", 60],
                  "/a/very/long/topic/name/" + "x" * 90: ["", 0]}  # fmt: skip
        files.append((f"at-f{i:02d}-am15-bp30.mcap", dict(start_ns=start, end_ns=start + int(6e9),
                      message_count=200 + i, topics=topics)))  # fmt: skip
    data = _bag.bag_metadata(files)
    fast = yaml.dump(data, Dumper=_bag._DUMPER, sort_keys=False)
    assert fast == yaml.safe_dump(data, sort_keys=False)
