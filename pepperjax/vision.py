r"""Sweet pepper detection in images and Prototype II's target search (thesis §2.2.3, §3.3.2).

This is image processing at the edge, written with NumPy, OpenCV and scikit-image (not JAX).
Images are ``(H, W, 3)`` ``uint8`` RGB arrays; pixel coordinates are 0-based ``(x, y) = (column,
row)`` with the centre of the top-left pixel at ``(0, 0)`` (so a centroid here is MATLAB's minus 1).

Recognition (§2.2.3, Fig. 2-10; constants from Appendix A):

1. **Background.** Grey (ITU-R BT.601 weights, MATLAB's ``rgb2gray``) ``> 0.1``, opened with a
   disk of radius 5, components smaller than 2000 px removed. The mask is *True on the scene* in
   front of the dark night-time background (the thesis's ``bck``, the pixels that are kept).
2. **Hotspots** (LED glare on the glossy fruit): grey ``> 0.85`` inside the scene, dilated with an
   11 x 11 square, then filled from their borders inwards (MATLAB ``roifill``, which solves the
   Laplace equation with the border as Dirichlet data). We use scikit-image's biharmonic
   inpainting: on a smooth synthetic field it is the closest of the library methods to the Laplace
   fill (see :func:`fill_hotspots` for the numbers).
   With ``VisionParams.hotspot_max_area`` set (not in the thesis), a bright region larger than that
   is an object overexposed by the LED (a leaf close to the camera), not glare: it is left unfilled
   and kept out of the fruit segments, so the fill does not paint fruit colour over it.
3. **Saturation window** ``0.5 < S <= 1`` of HSV (S = (max - min) / max), inside the scene.
4. **Clean-up**: opening with a disk of radius 10 px (the thesis's "20 pixels wide" disk,
   ``strel('disk', 10)``), then segments smaller than 7000 px removed. Appendix A does the opening
   before the area filter (the text lists them the other way round); we follow the code.
5. **Region properties** (8-connectivity, as MATLAB's ``regionprops`` on a logical image).

Every pixel constant is stated at the thesis's 1280 x 720 image and scaled to the image in hand:
areas by the pixel count ratio ``(W H) / (1280 * 720)``, lengths (radii, the dilation square, the
search tolerances) by the width ratio ``W / 1280`` (rows: ``H / 720``). See :class:`VisionParams`.

Prototype II's search (§3.3.2, Appendix A): the slider moves in 10 mm steps; a detected segment is
*registered* only if its centroid row lies within +-30 px of the camera's centre row; a detection is
the same target as one registered in the last three steps (slider heights less than 21 mm apart,
the code's ``H > position - 21``) if its centroid column is within 20 px; the registration whose
centroid row is closer to the centre row is kept. See :func:`register_targets`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, NamedTuple

import cv2
import numpy as np
from jaxtyping import ArrayLike, Bool, Float, UInt8
from skimage import measure, morphology

from ._errors import InputError

__all__ = [
    "PixelParams",
    "RegisteredTarget",
    "Target",
    "VisionParams",
    "background_mask",
    "detect",
    "fill_hotspots",
    "gray",
    "hotspot_mask",
    "register_targets",
    "saturation",
    "segment",
    "select_target",
    "targets_from_mask",
]

REFERENCE_SIZE = (1280, 720)  # (width, height) of the thesis's camera images



@dataclasses.dataclass(frozen=True)
class VisionParams:
    """Recognition constants (thesis Appendix A), pixel sizes stated at 1280 x 720.

    Parameters
    ----------
    background_gray : float
        Grey level (0-1) above which a pixel belongs to the scene, not the dark background. 0.1.
    background_open_radius : float
        Radius (px at 1280 wide) of the disk that opens the scene mask. 5.
    background_min_area : float
        Smallest scene component kept (px at 1280 x 720). 2000.
    hotspot_gray : float
        Grey level (0-1) above which a scene pixel is LED glare. 0.85.
    hotspot_dilate : float
        Side (px at 1280 wide) of the square that dilates the glare mask. 11.
    hotspot_max_area : float or None
        Largest glare region (px at 1280 x 720, after the dilation) that is filled. A larger
        region is not glare on a fruit but an object overexposed by the LED (a leaf close to the
        camera): it is neither filled nor part of any fruit segment. None (the thesis): every
        region is filled; ``inf`` the same. The apps' config leaves it unset, which means 12000
        on every rig but the thesis's (:func:`pepperjax.config.pipeline_config`).
    s_low, s_high : float
        Saturation window ``s_low < S <= s_high``. 0.5 and 1 (the code's ``s < 1.1``).
    min_area_px : float
        Smallest fruit segment kept (px at 1280 x 720). 7000.
    open_radius : float
        Radius (px at 1280 wide) of the disk that opens the fruit mask: the thesis's
        "20 pixels wide" disk, ``strel('disk', 10)``. 10.
    row_tolerance_px : float
        Registration band around the camera's centre row (px at 720 high). 30.
    column_tolerance_px : float
        Column distance (px at 1280 wide) under which two detections are the same target. 20.
    height_window_mm : float
        Slider distance under which a registration is "in the last three steps" (10 mm steps).
        21 (the code's ``H > position - 21``).
    inpaint : {"biharmonic", "ns", "telea"}
        Hotspot filling method (see :func:`fill_hotspots`). ``"biharmonic"``.
    inpaint_radius : float
        Neighbourhood radius (px at 1280 wide) of the OpenCV inpainting methods. 5.
    centre_row_px : float or None
        The row (px at 720 high) a target is registered at, and so the row :func:`select_target`
        picks the segment nearest to: the acquisition's setting, not a measured value. None: the
        camera's principal point row ``cc_y``. The thesis's code used 360 (Appendix A
        ``cam_center``; its calibrated ``cc_y`` was 294).
    target : {"registered", "centre_row"}
        How :func:`select_target` picks the target among the segments: the one whose centroid is
        nearest the registered target's centroid when the caller passes it (``"registered"``, the
        default: the target search's own record, e.g. a log's ``target_centroid_px``; without
        one, the centre row), or always the one whose centroid row is nearest the centre row
        (``"centre_row"``, the thesis code's pick). Several fruits at about the registration row
        make the centre-row pick the wrong one.
    reference_size : (int, int)
        ``(width, height)`` the pixel constants refer to. ``(1280, 720)``.
    """

    background_gray: float = 0.1
    background_open_radius: float = 5.0
    background_min_area: float = 2000.0
    hotspot_gray: float = 0.85
    hotspot_dilate: float = 11.0
    hotspot_max_area: float | None = None
    s_low: float = 0.5
    s_high: float = 1.0
    min_area_px: float = 7000.0
    open_radius: float = 10.0
    row_tolerance_px: float = 30.0
    column_tolerance_px: float = 20.0
    height_window_mm: float = 21.0
    inpaint: str = "biharmonic"
    inpaint_radius: float = 5.0
    centre_row_px: float | None = None
    target: str = "registered"
    reference_size: tuple[int, int] = REFERENCE_SIZE

    def __post_init__(self):
        for name in ("background_gray", "hotspot_gray", "s_low", "s_high"):
            v = getattr(self, name)
            if not np.isfinite(v) or not 0.0 <= v <= 1.0:
                raise InputError(name, v, "must be a level in [0, 1]")
        if self.s_low >= self.s_high:
            raise InputError("s_low", self.s_low, f"must be below s_high={self.s_high}")
        for name in (
            "background_open_radius", "background_min_area", "hotspot_dilate", "min_area_px",
            "open_radius", "row_tolerance_px", "column_tolerance_px", "height_window_mm",
            "inpaint_radius",
        ):
            v = getattr(self, name)
            if not np.isfinite(v) or v < 0:
                raise InputError(name, v, "must be a finite non-negative number")
        if self.hotspot_max_area is not None and not self.hotspot_max_area > 0:
            raise InputError(
                "hotspot_max_area", self.hotspot_max_area, "must be None or a positive area"
            )
        if self.centre_row_px is not None and not (
            np.isfinite(self.centre_row_px) and 0 <= self.centre_row_px <= self.reference_size[1]
        ):
            raise InputError(
                "centre_row_px", self.centre_row_px, "must be None or a row of the 720-row image"
            )
        if self.target not in ("centre_row", "registered"):
            raise InputError("target", self.target, "must be 'centre_row' or 'registered'")
        if self.inpaint not in ("ns", "telea", "biharmonic"):
            raise InputError("inpaint", self.inpaint, "must be 'ns', 'telea' or 'biharmonic'")
        w, h = self.reference_size
        if w <= 0 or h <= 0:
            raise InputError("reference_size", self.reference_size, "must be positive (w, h)")

    def at(self, width: int, height: int) -> PixelParams:
        """The pixel constants scaled to a ``width x height`` image (see module docstring)."""
        rw, rh = self.reference_size
        sx, sy = width / rw, height / rh
        sa = (width * height) / (rw * rh)
        dil = max(1, round(self.hotspot_dilate * sx))
        return PixelParams(
            background_open_radius=max(0, round(self.background_open_radius * sx)),
            background_min_area=max(0, round(self.background_min_area * sa)),
            hotspot_dilate=dil if dil % 2 == 1 else dil + 1,
            min_area_px=max(0, round(self.min_area_px * sa)),
            hotspot_max_area=(
                None
                if self.hotspot_max_area is None or not np.isfinite(self.hotspot_max_area)
                else max(1, round(self.hotspot_max_area * sa))
            ),
            open_radius=max(0, round(self.open_radius * sx)),
            row_tolerance_px=self.row_tolerance_px * sy,
            column_tolerance_px=self.column_tolerance_px * sx,
            inpaint_radius=max(1.0, self.inpaint_radius * sx),
        )


class PixelParams(NamedTuple):
    """Pixel constants of :class:`VisionParams` scaled to one image size (``VisionParams.at``)."""

    background_open_radius: int
    background_min_area: int
    hotspot_dilate: int
    min_area_px: int
    hotspot_max_area: int | None
    open_radius: int
    row_tolerance_px: float
    column_tolerance_px: float
    inpaint_radius: float


class Target(NamedTuple):
    """One detected fruit segment.

    Attributes
    ----------
    mask : (H, W) bool
        The segment's pixels.
    centroid : (float, float)
        Centre of mass ``(x, y)`` in 0-based pixels (column, row).
    bbox : (int, int, int, int)
        ``(x0, y0, w, h)``: first column and row of the segment and its width and height in px
        (pixels ``x0 .. x0 + w - 1`` are inside).
    area : int
        Pixel count.
    """

    mask: Bool[np.ndarray, "H W"]
    centroid: tuple[float, float]
    bbox: tuple[int, int, int, int]
    area: int


class RegisteredTarget(NamedTuple):
    """A target registered by Prototype II's search (:func:`register_targets`).

    Attributes
    ----------
    target : Target
        The detection in its best frame (centroid row closest to the centre row).
    frame_index : int
        Index of that frame in the search sequence.
    height_mm : float
        Slider height of that frame (mm), the ``image_height_mm`` of the measurement.
    image : (H, W, 3) uint8
        That frame.
    """

    target: Target
    frame_index: int
    height_mm: float
    image: UInt8[np.ndarray, "H W 3"]


# --------------------------------------------------------------------------------------------
# helpers


def _check_rgb(rgb: Any, field: str = "rgb") -> np.ndarray:
    arr = np.asarray(rgb)
    if arr.ndim != 3 or arr.shape[-1] != 3 or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise InputError(field, rgb, "must be an (H, W, 3) RGB image")
    if arr.dtype != np.uint8:
        raise InputError(field, rgb, f"must be uint8 (got {arr.dtype})")
    return arr


def _check_mask(mask: Any, shape: tuple[int, int], field: str) -> np.ndarray:
    arr = np.asarray(mask)
    if arr.shape != shape:
        raise InputError(field, mask, f"must be a boolean (H, W) = {shape} mask")
    if arr.dtype != bool:
        raise InputError(field, mask, f"must be boolean (got {arr.dtype})")
    return arr


def _params(params: VisionParams | None) -> VisionParams:
    if params is None:
        return VisionParams()
    if not isinstance(params, VisionParams):
        raise InputError("params", params, "must be a VisionParams (or None for the defaults)")
    return params


def _pixel_params(params: VisionParams | None, rgb: np.ndarray) -> tuple[VisionParams, PixelParams]:
    params = _params(params)
    return params, params.at(rgb.shape[1], rgb.shape[0])


def _open(mask: np.ndarray, radius: int) -> np.ndarray:
    """Binary opening with a disk (MATLAB ``imopen(bw, strel('disk', radius))``)."""
    if radius <= 0:
        return mask
    se = morphology.disk(radius).astype(np.uint8)
    return cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, se).astype(bool)


def _area_open(mask: np.ndarray, min_area: int) -> np.ndarray:
    """Remove 8-connected components under ``min_area`` px (MATLAB ``bwareaopen``)."""
    if min_area <= 1:
        return mask
    return morphology.remove_small_objects(mask, max_size=min_area - 1, connectivity=2)


def _small_components(mask: np.ndarray, max_area: int) -> np.ndarray:
    """Keep only the 8-connected components of at most ``max_area`` px (what
    :func:`_area_open` removes at ``max_area + 1``)."""
    return mask & ~_area_open(mask, max_area + 1)


def gray(rgb: ArrayLike) -> Float[np.ndarray, "H W"]:
    """Grey level in [0, 1] with MATLAB's ``rgb2gray`` weights (0.2989 R + 0.5870 G + 0.1140 B)."""
    arr = _check_rgb(rgb).astype(np.float32) / 255.0
    return (arr @ np.array([0.2989, 0.5870, 0.1140], dtype=np.float32)).astype(np.float32)


# --------------------------------------------------------------------------------------------
# recognition stages


def background_mask(
    rgb: ArrayLike, params: VisionParams | None = None
) -> Bool[np.ndarray, "H W"]:
    """Scene mask: True on pixels in front of the dark background (thesis §2.2.3, ``bck``).

    Grey ``> params.background_gray`` (0.1), opened with a disk (radius 5 px at 1280 wide),
    components below ``background_min_area`` (2000 px at 1280 x 720) removed.
    """
    rgb = _check_rgb(rgb)
    params, px = _pixel_params(params, rgb)
    m = gray(rgb) > params.background_gray
    return _area_open(_open(m, px.background_open_radius), px.background_min_area)


def hotspot_mask(
    rgb: ArrayLike,
    background: ArrayLike,
    params: VisionParams | None = None,
) -> Bool[np.ndarray, "H W"]:
    """LED glare to fill: grey ``> 0.85`` inside the scene, dilated with an 11 x 11 square.

    ``background`` is the scene mask of :func:`background_mask`. The square side scales with the
    image width and is kept odd.
    """
    rgb = _check_rgb(rgb)
    bg = _check_mask(background, rgb.shape[:2], "background")
    params, px = _pixel_params(params, rgb)
    m = (gray(rgb) > params.hotspot_gray) & bg
    k = px.hotspot_dilate
    if k > 1 and m.any():
        m = cv2.dilate(m.astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool)
    return m


def fill_hotspots(
    rgb: ArrayLike,
    mask: ArrayLike,
    params: VisionParams | None = None,
    *,
    method: str | None = None,
) -> UInt8[np.ndarray, "H W 3"]:
    """Fill the masked pixels from their borders inwards (MATLAB ``roifill``), per channel.

    Parameters
    ----------
    rgb : (H, W, 3) uint8
    mask : (H, W) bool
        Pixels to replace (:func:`hotspot_mask`).
    params : VisionParams, optional
        ``inpaint`` (method) and ``inpaint_radius``.
    method : {"ns", "telea", "biharmonic"}, optional
        Overrides ``params.inpaint``.

    Notes
    -----
    ``roifill`` solves the Laplace equation inside the region with the border pixels as boundary
    values. Measured on a smooth synthetic field (``100 + 60 sin(x/40) cos(y/50) + 0.3 x``,
    320 x 180 uint8, a 31 x 31 and a 21 x 41 hole) against an exact sparse Laplace solve, the mean
    absolute difference inside the holes is 0.47 grey levels for
    ``skimage.restoration.inpaint_biharmonic``, 1.98 for ``cv2.INPAINT_NS`` and 3.03 for
    ``cv2.INPAINT_TELEA`` (errors against the true field: 0.29, 1.69, 2.97; the Laplace fill
    itself: 0.35). Hence ``"biharmonic"`` is the default. It is the slowest: 0.41 s for six
    50 x 50 holes in a 1280 x 720 frame against 0.034 s for ``"ns"``; choose ``"ns"`` where the
    time budget is tight. ``tests/test_vision.py`` re-measures the ranking.
    """
    rgb = _check_rgb(rgb)
    m = _check_mask(mask, rgb.shape[:2], "mask")
    params, px = _pixel_params(params, rgb)
    method = params.inpaint if method is None else method
    if method not in ("ns", "telea", "biharmonic"):
        raise InputError("method", method, "must be 'ns', 'telea' or 'biharmonic'")
    if not m.any():
        return rgb.copy()
    if method == "biharmonic":
        from skimage.restoration import inpaint_biharmonic

        out = inpaint_biharmonic(rgb.astype(np.float64) / 255.0, m, channel_axis=-1)
        return np.clip(np.rint(out * 255.0), 0, 255).astype(np.uint8)
    flag = cv2.INPAINT_NS if method == "ns" else cv2.INPAINT_TELEA
    return cv2.inpaint(np.ascontiguousarray(rgb), m.astype(np.uint8), px.inpaint_radius, flag)


def saturation(rgb: ArrayLike) -> Float[np.ndarray, "H W"]:
    """HSV saturation ``S = (max - min) / max`` in [0, 1], 0 where max = 0 (MATLAB ``rgb2hsv``)."""
    arr = _check_rgb(rgb).astype(np.float32)
    mx = arr.max(axis=-1)
    mn = arr.min(axis=-1)
    return np.where(mx > 0, (mx - mn) / np.maximum(mx, 1.0), 0.0).astype(np.float32)


def segment(
    rgb: ArrayLike, params: VisionParams | None = None
) -> Bool[np.ndarray, "H W"]:
    """Fruit pixels of one image: the whole recognition chain of thesis §2.2.3 (Fig. 2-10).

    Scene mask, hotspots filled, saturation window ``s_low < S <= s_high`` inside the scene,
    opening with a disk (radius 10 px at 1280 wide), segments below ``min_area_px`` (7000 px at
    1280 x 720) removed.
    """
    rgb = _check_rgb(rgb)
    params, px = _pixel_params(params, rgb)
    scene = background_mask(rgb, params)
    hot = hotspot_mask(rgb, scene, params)
    glare = hot if px.hotspot_max_area is None else _small_components(hot, px.hotspot_max_area)
    filled = fill_hotspots(rgb, glare, params)
    s = saturation(filled)
    m = (s > params.s_low) & (s <= params.s_high) & scene & (glare | ~hot)
    return _area_open(_open(m, px.open_radius), px.min_area_px)


def targets_from_mask(mask: ArrayLike) -> list[Target]:
    """Region properties of a fruit mask (8-connectivity), largest first."""
    m = np.asarray(mask)
    if m.ndim != 2 or m.dtype != bool:
        raise InputError("mask", mask, "must be a boolean (H, W) mask")
    labels = measure.label(m, connectivity=2)
    out = []
    for reg in measure.regionprops(labels):
        r0, c0, r1, c1 = reg.bbox
        cy, cx = reg.centroid
        out.append(
            Target(
                mask=labels == reg.label,
                centroid=(float(cx), float(cy)),
                bbox=(int(c0), int(r0), int(c1 - c0), int(r1 - r0)),
                area=int(reg.area),
            )
        )
    out.sort(key=lambda t: -t.area)
    return out


def detect(rgb: ArrayLike, params: VisionParams | None = None) -> list[Target]:
    """Detected fruit segments of one image, largest first (thesis §2.2.3).

    Parameters
    ----------
    rgb : (H, W, 3) uint8
    params : VisionParams, optional
        Thesis defaults (scaled to the image) if omitted.

    Returns
    -------
    list of Target
    """
    return targets_from_mask(segment(rgb, params))


# --------------------------------------------------------------------------------------------
# Prototype II search


def _centre_row(
    camera: Any,
    centre_row: float | None,
    params: VisionParams | None = None,
    height_px: int | None = None,
) -> float:
    """``centre_row`` if given, else ``params.centre_row_px`` scaled to ``height_px`` rows, else
    the camera's ``cc_y`` (all 0-based rows of the image at hand)."""
    if centre_row is not None:
        return float(centre_row)
    if params is not None and params.centre_row_px is not None and height_px is not None:
        return float(params.centre_row_px) * height_px / params.reference_size[1]
    cc = getattr(camera, "cc", None)
    if cc is None:
        raise InputError("camera", camera, "must have a principal point cc (or pass centre_row)")
    return float(np.asarray(cc)[1])


def select_target(
    rgb: ArrayLike,
    camera: Any,
    params: VisionParams | None = None,
    *,
    centre_row: float | None = None,
    registered_px: np.ndarray | Sequence[float] | None = None,
) -> Target | None:
    """The detected segment whose centroid row is nearest the centre row, or None.

    Used when a measurement carries only its registration frame. The centre row (0-based) is
    ``centre_row`` if given, else ``params.centre_row_px`` (the registration row, scaled to this
    image), else the camera's ``cc[1]``. With ``params.target == "registered"`` and the
    registered target's centroid ``registered_px`` (x, y; px of this image), the segment whose
    centroid is nearest it instead.
    """
    p = _params(params)
    c = _centre_row(camera, centre_row, p, int(np.shape(rgb)[0]))
    targets = detect(rgb, params)
    if not targets:
        return None
    if p.target == "registered" and registered_px is not None:
        r = np.asarray(registered_px, float).reshape(2)
        if np.all(np.isfinite(r)):
            return min(targets, key=lambda t: float(np.hypot(*(np.asarray(t.centroid) - r))))
    return min(targets, key=lambda t: abs(t.centroid[1] - c))


def register_targets(
    frames: Sequence[Any],
    camera: Any,
    params: VisionParams | None = None,
    *,
    row_tolerance_px: float | None = None,
    column_tolerance_px: float | None = None,
    height_window_mm: float | None = None,
    centre_row: float | None = None,
) -> list[RegisteredTarget]:
    """Prototype II's target search over a sequence of frames (thesis §3.3.2, Appendix A).

    Parameters
    ----------
    frames : sequence of (slider_height_mm, rgb)
        The search images in acquisition order (one every 10 mm of slider travel).
    camera : Camera
        Its principal point row ``cc[1]`` (0-based) is the centre row unless
        ``params.centre_row_px`` or ``centre_row`` says otherwise. The thesis's code used the
        image's middle row (360) although its calibration gave ``cc_y`` = 294 (0-based); set
        ``VisionParams(centre_row_px=360)`` or pass ``centre_row`` to reproduce that.
    params : VisionParams, optional
        Recognition constants and the search tolerances.
    row_tolerance_px, column_tolerance_px, height_window_mm : float, optional
        Override ``params`` (30 px at 720 rows, 20 px at 1280 columns, 21 mm); the pixel values
        given here are used as they are, not scaled.
    centre_row : float, optional
        Override the centre row.

    Returns
    -------
    list of RegisteredTarget
        In registration order.

    Notes
    -----
    A detection registers only if ``|cy - centre_row| < row_tolerance``. It is the same target as
    a registration made within ``height_window_mm`` of slider travel (the last three 10 mm steps)
    whose centroid column is within ``column_tolerance``; then the detection replaces that
    registration if its row is closer to the centre row, else it is dropped. Otherwise it is a new
    target. Comparisons are strict, as in the code.
    """
    if isinstance(frames, str | bytes) or not isinstance(frames, Sequence):
        raise InputError("frames", frames, "must be a sequence of (slider_height_mm, rgb) pairs")
    params = _params(params)
    first = frames[0] if len(frames) else None
    h0 = (int(np.shape(first[1])[0]) if isinstance(first, Sequence) and len(first) == 2
          else None)  # fmt: skip
    c = _centre_row(camera, centre_row, params, h0)
    registered: list[RegisteredTarget] = []
    window = params.height_window_mm if height_window_mm is None else float(height_window_mm)
    for i, frame in enumerate(frames):
        if not isinstance(frame, Sequence) or len(frame) != 2:
            raise InputError(f"frames[{i}]", frame, "must be a (slider_height_mm, rgb) pair")
        h = float(frame[0])
        if not np.isfinite(h):
            raise InputError(f"frames[{i}][0]", frame[0], "slider height must be finite (mm)")
        rgb = _check_rgb(frame[1], f"frames[{i}][1]")
        px = params.at(rgb.shape[1], rgb.shape[0])
        row_tol = px.row_tolerance_px if row_tolerance_px is None else float(row_tolerance_px)
        col_tol = (
            px.column_tolerance_px if column_tolerance_px is None else float(column_tolerance_px)
        )
        for t in detect(rgb, params):
            cx, cy = t.centroid
            if not abs(cy - c) < row_tol:
                continue
            same = [
                k
                for k, r in enumerate(registered)
                if abs(r.height_mm - h) < window and abs(r.target.centroid[0] - cx) < col_tol
            ]
            new = RegisteredTarget(target=t, frame_index=i, height_mm=h, image=rgb)
            if not same:
                registered.append(new)
                continue
            k = min(same, key=lambda k: abs(registered[k].target.centroid[0] - cx))
            if abs(cy - c) < abs(registered[k].target.centroid[1] - c):
                registered[k] = new
    return registered
