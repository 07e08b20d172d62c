"""Tests of pepperjax.vision on synthetic frames drawn here (dark background, low-S leaves,
saturated green fruit ellipses with white LED hotspots)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spl
from skimage.color import rgb2hsv

from pepperjax import InputError, vision
from pepperjax.camera import Camera

W, H = 320, 180  # a quarter of the thesis's 1280 x 720
FRUIT_RGB = (30, 160, 25)  # S = 0.84
LEAF_RGB = (110, 150, 105)  # S = 0.30


def draw(fruits, *, w=W, h=H, seed=0, hotspots=True, leaves=True):
    """Frame with fruit ellipses ``(cx, cy, ax, ay)`` (px); returns (rgb, [mask per fruit])."""
    rng = np.random.default_rng(seed)
    img = (8 + rng.integers(0, 6, (h, w, 3))).astype(np.uint8)
    if leaves:
        for cx, cy in ((0.19, 0.28), (0.81, 0.78), (0.78, 0.22)):
            cv2.ellipse(img, (int(cx * w), int(cy * h)), (w // 7, h // 7), 30, 0, 360, LEAF_RGB, -1)
    masks = []
    for cx, cy, ax, ay in fruits:
        m = np.zeros((h, w), np.uint8)
        cv2.ellipse(m, (int(cx), int(cy)), (int(ax), int(ay)), 0, 0, 360, 1, -1)
        m = m.astype(bool)
        img[m] = FRUIT_RGB
        if hotspots:
            centre = (int(cx - ax / 3), int(cy - ay / 3))
            cv2.circle(img, centre, max(2, int(ax / 6)), (255, 255, 255), -1)
        masks.append(m)
    return img, masks


def _truth(m):
    ys, xs = np.nonzero(m)
    return (xs.mean(), ys.mean()), (xs.min(), ys.min(), np.ptp(xs) + 1, np.ptp(ys) + 1), m.sum()


def test_detect_matches_drawn_fruit_sorted_by_area():
    fruits = [(90, 80, 22, 34), (230, 100, 30, 45), (160, 30, 7, 9)]  # last: below min area
    img, masks = draw(fruits)
    targets = vision.detect(img)
    assert len(targets) == 2
    assert targets[0].area > targets[1].area
    for t, m in zip(targets, (masks[1], masks[0]), strict=True):
        (cx, cy), bbox, area = _truth(m)
        assert abs(t.centroid[0] - cx) < 0.5 and abs(t.centroid[1] - cy) < 0.5
        assert np.all(np.abs(np.subtract(t.bbox, bbox)) <= 1)
        assert abs(t.area - area) <= 0.02 * area
        assert t.mask.shape == (H, W) and t.mask.dtype == bool
        assert (t.mask & m).sum() >= 0.98 * area


def test_without_filling_the_hotspot_breaks_the_segment():
    img, masks = draw([(160, 90, 30, 45)])
    filled = vision.segment(img)
    assert abs(int(filled.sum()) - int(masks[0].sum())) <= 0.02 * masks[0].sum()
    # without hotspot removal the white glare (S = 0) is a hole in the saturation window
    white = np.all(img == 255, axis=-1)
    assert white.sum() > 30
    assert not (vision.saturation(img)[white] > 0.5).any()
    assert filled[white].all()


def test_background_and_hotspot_masks():
    img, masks = draw([(160, 90, 30, 45)], leaves=False)
    img[5, 5] = 200  # an isolated bright speck: opened away
    scene = vision.background_mask(img)
    assert not scene[5, 5]
    assert scene[masks[0]].mean() > 0.99
    assert not scene[~masks[0]].any()
    hot = vision.hotspot_mask(img, scene)
    white = np.all(img == 255, axis=-1)
    assert white.any() and hot[white].all()
    # dilated by a 3 x 3 square at this size (11 x 11 at 1280 wide)
    dil = cv2.dilate(white.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert np.array_equal(hot, dil & np.ones_like(dil))


@pytest.mark.parametrize("method", ["biharmonic", "ns", "telea"])
def test_fill_hotspots_restores_fruit_colour_and_saturation(method):
    img, masks = draw([(160, 90, 30, 45)], leaves=False)
    hot = vision.hotspot_mask(img, vision.background_mask(img))
    out = vision.fill_hotspots(img, hot, method=method)
    inner = hot & masks[0]
    assert inner.sum() > 20
    err = np.abs(out[inner].astype(int) - np.array(FRUIT_RGB)).max()
    assert err <= 12, err
    assert vision.saturation(out)[inner].min() > 0.5
    assert np.array_equal(out[~hot], img[~hot])


def _laplace_fill(img: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Exact discrete Laplace fill with the border as Dirichlet data (what roifill solves)."""
    ys, xs = np.nonzero(mask)
    idx = -np.ones(mask.shape, int)
    idx[ys, xs] = np.arange(len(ys))
    rows, cols, vals = [np.arange(len(ys))], [np.arange(len(ys))], [np.full(len(ys), 4.0)]
    b = np.zeros(len(ys))
    for dy, dx in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        nb = idx[ys + dy, xs + dx]
        inside = nb >= 0
        rows.append(np.flatnonzero(inside))
        cols.append(nb[inside])
        vals.append(-np.ones(inside.sum()))
        b[~inside] += img[ys[~inside] + dy, xs[~inside] + dx]
    A = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))))
    out = img.astype(float).copy()
    out[ys, xs] = spl.spsolve(A, b)
    return out


def test_default_inpainting_is_closest_to_laplace_fill():
    yy, xx = np.mgrid[0:H, 0:W].astype(float)
    field = 100 + 60 * np.sin(xx / 40) * np.cos(yy / 50) + 0.3 * xx
    g = np.clip(np.rint(field), 0, 255).astype(np.uint8)
    rgb = np.stack([g, g, g], -1)
    mask = np.zeros((H, W), bool)
    mask[60:91, 100:131] = True
    mask[40:61, 200:241] = True
    ref = _laplace_fill(g, mask)
    err = {
        m: np.abs(vision.fill_hotspots(rgb, mask, method=m)[..., 0] - ref)[mask].mean()
        for m in ("biharmonic", "ns", "telea")
    }
    assert vision.VisionParams().inpaint == min(err, key=err.get)
    assert err["biharmonic"] < 1.0


def test_saturation_matches_skimage():
    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, (20, 30, 3)).astype(np.uint8)
    img[0, 0] = 0
    np.testing.assert_allclose(vision.saturation(img), rgb2hsv(img)[..., 1], atol=1e-6)


def test_params_scale_with_image_size():
    p = vision.VisionParams()
    full = p.at(1280, 720)
    assert (full.min_area_px, full.open_radius, full.background_open_radius) == (7000, 10, 5)
    assert (full.background_min_area, full.hotspot_dilate, full.row_tolerance_px) == (2000, 11, 30)
    half = p.at(640, 360)
    assert (half.min_area_px, half.open_radius, half.background_min_area) == (1750, 5, 500)
    assert half.hotspot_dilate % 2 == 1 and half.row_tolerance_px == 15


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("s_low", 1.5),
        ("min_area_px", -1.0),
        ("inpaint", "magic"),
        ("hotspot_gray", float("nan")),
        ("hotspot_max_area", 0.0),
    ],
)
def test_params_reject_bad_values(field, value):
    with pytest.raises(InputError, match=field):
        vision.VisionParams(**{field: value})


def test_bad_images_raise_naming_the_field():
    with pytest.raises(InputError, match="rgb"):
        vision.detect(np.zeros((10, 10), np.uint8))
    with pytest.raises(InputError, match="rgb"):
        vision.detect(np.zeros((10, 10, 3), np.float32))
    with pytest.raises(InputError, match="mask"):
        vision.fill_hotspots(np.zeros((10, 10, 3), np.uint8), np.zeros((9, 10), bool))
    with pytest.raises(InputError, match=r"frames\[0\]"):
        vision.register_targets([np.zeros((10, 10, 3), np.uint8)], quarter_camera())


def quarter_camera() -> Camera:
    """The thesis camera (Appendix A: fc 1331/1330, cc 737/294 1-based) at 320 x 180."""
    s = 0.25
    return Camera(
        fc=np.array([1331.0, 1330.0]) * s,
        cc=(np.array([737.0, 294.0]) + 0.5) * s - 0.5,
        kc=np.array([-0.4105, 0.2105, 0.0024, -0.0009, 0.0]),
        alpha_c=0.0,
        image_size=(W, H),
    )


@pytest.fixture(scope="module")
def camera():
    return quarter_camera()


def test_register_targets_keeps_frame_closest_to_centre_row(camera):
    c = float(camera.cc[1])
    r0 = round(c)
    offsets = [-12, -9, -6, -3, 0, 3, 6, 9, 12]  # row of fruit A, 3 px per 10 mm step
    frames = []
    for k, dy in enumerate(offsets):
        fruits = [(100, r0 + dy, 20, 30)]
        if k >= 3:  # a second fruit, far to the right, passing the centre row later
            fruits.append((240, r0 + 3 * (k - 7), 20, 30))
        img, _ = draw(fruits, seed=k)
        frames.append((10.0 * k, img))
    regs = vision.register_targets(frames, camera)
    assert len(regs) == 2
    by_col = sorted(regs, key=lambda r: r.target.centroid[0])
    assert by_col[0].frame_index == 4 and by_col[0].height_mm == 40.0
    assert by_col[1].frame_index == 7 and by_col[1].height_mm == 70.0
    for r in regs:
        assert abs(r.target.centroid[1] - c) < 1.0
        assert r.image is frames[r.frame_index][1]
    # only frames within the +-30 px (7.5 px here) band can register at all
    assert vision.register_targets(frames[:2], camera) == []


def test_register_targets_new_target_after_three_steps(camera):
    """A fruit seen again after more than 21 mm of travel is registered anew (Appendix A)."""
    r0 = round(float(camera.cc[1]))
    img, _ = draw([(100, r0, 20, 30)])
    regs = vision.register_targets([(0.0, img), (10.0, img), (30.0, img)], camera)
    assert [r.frame_index for r in regs] == [0, 2]


def test_select_target_nearest_centre_row(camera):
    c = float(camera.cc[1])
    img, masks = draw([(80, 40, 25, 30), (230, round(c) + 5, 18, 26)])
    t = vision.select_target(img, camera)
    assert t is not None and t.mask[masks[1]].mean() > 0.95
    dark = np.full((H, W, 3), 5, np.uint8)
    assert vision.select_target(dark, camera) is None


def test_select_target_by_registration_row_or_registered_centroid(camera):
    # two fruits near the registration band: the row rule picks the one nearest the configured
    # row, the registered rule the one nearest the centroid the target search logged
    c = float(camera.cc[1])
    img, masks = draw([(80, round(c) + 4, 18, 26), (230, round(c) + 16, 18, 26)])
    assert vision.select_target(img, camera).mask[masks[0]].mean() > 0.95
    row = (c + 16) * vision.REFERENCE_SIZE[1] / H  # the second fruit's row, at 720 rows
    t = vision.select_target(img, camera, vision.VisionParams(centre_row_px=row))
    assert t.mask[masks[1]].mean() > 0.95
    reg = vision.VisionParams(target="registered")
    t = vision.select_target(img, camera, reg, registered_px=(232.0, c + 14))
    assert t.mask[masks[1]].mean() > 0.95
    # without a record (or a non-finite one) the registered rule falls back to the row
    assert vision.select_target(img, camera, reg).mask[masks[0]].mean() > 0.95
    t = vision.select_target(img, camera, reg, registered_px=(np.nan, 0.0))
    assert t.mask[masks[0]].mean() > 0.95
    # the default rule is the registered one; the centre-row rule ignores a record
    t = vision.select_target(img, camera, registered_px=(232.0, c + 14))
    assert t.mask[masks[1]].mean() > 0.95
    row_rule = vision.VisionParams(target="centre_row")
    t = vision.select_target(img, camera, row_rule, registered_px=(232.0, c + 14))
    assert t.mask[masks[0]].mean() > 0.95
    with pytest.raises(InputError, match="target"):
        vision.VisionParams(target="nearest")
    with pytest.raises(InputError, match="centre_row_px"):
        vision.VisionParams(centre_row_px=-5.0)


def test_an_overexposed_leaf_is_not_glare_with_hotspot_max_area():
    # a fruit with its small glare, and in front of its upper half a leaf overexposed by the LED
    img, masks = draw([(160, 100, 30, 45)], leaves=False)
    leaf = np.zeros((H, W), np.uint8)
    cv2.ellipse(leaf, (160, 45), (60, 28), 0, 0, 360, 1, -1)
    leaf = leaf.astype(bool)
    img[leaf] = (250, 255, 248)
    fruit = masks[0] & ~leaf
    thesis = vision.segment(img)
    # the thesis fills every glare region: fruit colour flows into the leaf
    assert (thesis & leaf).sum() > 0.2 * leaf.sum()
    p = vision.VisionParams(hotspot_max_area=12000.0)  # 750 px at 320 x 180
    assert p.at(W, H).hotspot_max_area == 750
    seg = vision.segment(img, p)
    assert not (seg & leaf).any()
    assert (seg & fruit).sum() >= 0.9 * fruit.sum()  # the fruit's own glare is still filled
    # without a region above the limit the segment is the thesis's, pixel for pixel
    plain, _ = draw([(160, 90, 30, 45)])
    assert np.array_equal(vision.segment(plain, p), vision.segment(plain))
