"""Simulated datasets: the angle test and greenhouse scenes, measured with Prototype II's protocol.

Protocol (thesis §3.3.2, :class:`Protocol`)
-------------------------------------------
1. *Search*: the slider steps by 10 mm (on a 10 mm grid from home) and a frame is rendered at
   each stop (:func:`pepperjax.sim.camera.render`). The twin uses an **oracle detector**: the
   target's pixels are the frame's ground-truth labels (``labels == target + 1``), so the
   search does not depend on the vision module. The target is registered in the first frame
   whose label centroid row is within ``+-centre_tol_px`` (30 px at 1280 px width, scaled with
   the image) of the camera's principal point row ``cc_y``; if the centroid jumps past the
   window between two frames (possible in reduced images), the frame closest to ``cc_y`` is
   taken. To keep renders few, the search starts ``pre_steps`` stops below the height at which
   the fruit's axis midpoint would be centred (known from the truth), not where it first enters
   the view.
2. *Slices*: with the registration frame at slider height ``H``, the camera centre is at
   ``z = H + c`` (``c = 65`` mm for the default extrinsics), so 51 LIDAR slices are taken at
   slider heights ``H + c + (-50, -48, ..., 50)`` mm.

Each measurement is a :class:`pepperjax.io.Measurement` written through
:class:`pepperjax.io.DatasetWriter` (one MCAP file per measurement + ``manifest.jsonl``).
Everything is deterministic given ``seed`` (explicit PRNG keys per measurement; NumPy generators
seeded from them); the angle test runs in ``n_jobs`` joblib processes.
"""

from __future__ import annotations

import functools
import math
import os
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from .._errors import InputError
from ..protocol import Protocol  # one protocol object for the twin and the rig
from . import lidar as _lidar
from . import profiles as _profiles
from . import rig as _rig
from .fruits import Fruit, lab_set, sample_population
from .world import Capsule, Leaf, Scene

__all__ = [
    "DEFAULT_CAMERA_FROM_LIDAR",
    "OCCLUSION_TYPES",
    "Protocol",
    "angle_test",
    "greenhouse",
    "measure",
    "occlusion_type",
]

#: Default extrinsics (architecture.md, frame C): x_C = -y_M, y_C = -z_M, z_C = x_M; t (0, 65, 5).
DEFAULT_CAMERA_FROM_LIDAR = (
    np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]]),
    np.array([0.0, 65.0, 5.0]),
)

#: Occlusion types of the greenhouse test (thesis §3.3.3) and the covered-fraction bins we use.
OCCLUSION_TYPES = ("I", "II", "III", "IV")
_OCC_EDGES = (0.05, 0.2, 0.45)  # I < 5 % <= II < 20 % <= III < 45 % <= IV
_OCC_TARGET = (0.0, 0.1, 0.3, 0.6)
_SLOT_NS = 60_000_000_000  # one measurement a minute: a dataset is stamped as one session


def occlusion_type(fraction: float) -> str:
    """Thesis occlusion type for a covered fraction: I ~0 (< 5 %), II ~10 % (< 20 %),
    III ~30 % (< 45 %), IV > 50 % (>= 45 %)."""
    return OCCLUSION_TYPES[int(np.searchsorted(_OCC_EDGES, float(fraction), side="right"))]


def _camera_height_offset(camera_from_lidar) -> float:
    """``c`` with the camera centre at ``z = h + c`` in M."""
    R = np.asarray(camera_from_lidar[0], float)
    t = np.asarray(camera_from_lidar[1], float)
    return float(-(R.T @ t)[2])


def _render(scene, camera, h, cfl, key):
    from . import camera as _cam  # the renderer (sim.camera)

    return _cam.render(scene, camera, float(h), cfl, key=key)


def measure(
    scene: Scene,
    target: int,
    *,
    key: jax.Array,
    camera,
    camera_from_lidar=DEFAULT_CAMERA_FROM_LIDAR,
    spec: _lidar.LidarSpec = _lidar.URG04LX,
    protocol: Protocol = Protocol(),
    centre_z_mm: float,
    render_cfl=None,
    scan_offset_mm: float | None = None,
    register_row_px: float | None = None,
    errors: _lidar.RangeErrors | None = None,
    bias_mm: float = 0.0,
    slider_sd_mm: float = 0.0,
    scan_shift_mm: float = 0.0,
) -> dict[str, Any] | None:
    """Run the protocol on fruit ``target`` of ``scene``; None if it was never registered.

    Parameters
    ----------
    centre_z_mm : float
        Height in M of the target's axis midpoint (where the search should end up).
    camera_from_lidar
        The *nominal* extrinsics: they place the slices (unless ``scan_offset_mm``).
    render_cfl : optional
        The *true* extrinsics the frames are rendered with (None: ``camera_from_lidar``).
    scan_offset_mm : float, optional
        Slices centred at ``H + scan_offset_mm`` (the thesis code's ``lidar_cor``); None: at
        the nominal camera height.
    register_row_px : float, optional
        Row (at 1280 px width, scaled) the centroid must reach; None: ``cc_y``.
    errors, bias_mm
        Systematic LIDAR errors and this measurement's range bias
        (:func:`pepperjax.sim.lidar.scan_many`).
    slider_sd_mm : float
        Random slider positioning error per stop: frames and slices are taken at the
        commanded height plus it; the returned heights are the commanded ones.
    scan_shift_mm : float
        The slices are taken this much above their registered place (and recorded there).

    Returns
    -------
    dict
        ``frames`` (search frames before the registration, ``(h, image)``), ``image``,
        ``labels``, ``image_height_mm`` (``H``), ``heights_mm`` (51,), ``raw`` (51, 682) SCIP
        values, ``centroid_px`` (x, y).
    """
    w, _ = camera.image_size
    sc = w / 1280.0
    tol = protocol.centre_tol_px * sc
    min_px = max(1, round(protocol.min_target_px * sc * sc))
    cy0 = float(camera.cc[1]) if register_row_px is None else float(register_row_px) * sc
    c_off = _camera_height_offset(camera_from_lidar)
    cfl_r = camera_from_lidar if render_cfl is None else render_cfl
    step = protocol.search_step_mm
    h = math.floor((centre_z_mm - _camera_height_offset(cfl_r)) / step - protocol.pre_steps) * step
    k_frames, k_lidar = jax.random.split(key)
    if slider_sd_mm:
        k_lidar, k_slider = jax.random.split(k_lidar)
        slider = np.random.default_rng(np.asarray(jax.random.bits(k_slider, (4,))).tolist())

        def true_h(hh):
            return hh + slider_sd_mm * slider.standard_normal(np.shape(hh))
    else:

        def true_h(hh):
            return hh

    frames: list = []
    best = None  # (|dy|, h, frame, centroid)
    restarted = False
    i = 0
    while i < protocol.max_frames:
        fr = _render(scene, camera, true_h(h), cfl_r, jax.random.fold_in(k_frames, i))
        i += 1
        mask = fr.labels == target + 1
        n = int(mask.sum())
        if n >= min_px:
            rows, cols = np.nonzero(mask)
            cy, cx = float(rows.mean()), float(cols.mean())
            dy = cy - cy0
            if best is None and dy > tol and not restarted:
                # started above the fruit: go down and search again
                restarted = True
                h -= (protocol.pre_steps + 3) * step
                frames = []
                continue
            cand = (abs(dy), h, fr, (cx, cy))
            if abs(dy) <= tol:
                best = cand
                break
            if best is not None and dy > tol:
                break  # jumped past the window: keep the closest frame
            if best is None or abs(dy) < best[0]:
                best = cand
        frames.append((float(h), fr.image))
        h += step
    if best is None:
        return None
    _, H, fr, centroid = best
    frames = [(fh, im) for fh, im in frames if fh < H]
    c_scan = c_off if scan_offset_mm is None else float(scan_offset_mm)
    heights = H + c_scan + float(scan_shift_mm) + protocol.slice_offsets
    if errors is None and not slider_sd_mm:
        raw = _lidar.scan_many(scene, heights, key=k_lidar, spec=spec)
    else:
        raw = _lidar.scan_many(
            scene, true_h(heights), key=k_lidar, spec=spec, errors=errors, bias_mm=bias_mm
        )
    return dict(
        frames=frames,
        image=fr.image,
        labels=fr.labels,
        image_height_mm=float(H),
        heights_mm=np.asarray(heights, float),
        raw=np.asarray(raw),
        centroid_px=centroid,
    )


def covered_fraction(
    target_alone: Scene, labels: np.ndarray, target: int, camera, h: float, camera_from_lidar
) -> float:
    """Covered fraction of fruit ``target`` in a frame at slider height ``h``.

    ``1 - |visible & alone| / |alone|``: ``visible`` = ``labels == target + 1`` (the rendered
    frame's first-hit labels), ``alone`` = pixels whose ray hits the target with nothing else in
    the scene (``target_alone``, e.g. ``scene.only(fruits=[target])``), by ray casting.
    """
    from . import camera as _cam

    rays_c, valid = _cam.camera_rays(camera)
    R_mc, o = _cam.camera_pose(h, camera_from_lidar)
    d = rays_c @ R_mc.T
    org = jnp.broadcast_to(o, d.shape)
    alone = target_alone.raycast(org, d, max_dist_mm=3000.0)
    full = np.asarray(alone.hit & valid)
    n_full = int(full.sum())
    if n_full == 0:
        return 1.0
    vis = np.asarray(labels).reshape(-1) == target + 1
    return float(1.0 - (vis & full).sum() / n_full)


def _labels_of(scene: Scene, camera, h: float, camera_from_lidar) -> np.ndarray:
    """First-hit fruit labels (index + 1, 0 else) of a frame, by ray casting (no shading)."""
    from . import camera as _cam

    rays_c, valid = _cam.camera_rays(camera)
    R_mc, o = _cam.camera_pose(h, camera_from_lidar)
    d = rays_c @ R_mc.T
    hit = scene.raycast(jnp.broadcast_to(o, d.shape), d, max_dist_mm=3000.0)
    lab = np.where(np.asarray(hit.hit & (hit.kind == 1) & valid), np.asarray(hit.index) + 1, 0)
    return lab


def _fruit_meta(fruit: Fruit, fid: Any) -> dict[str, Any]:
    d = {"id": fid}
    for name in (
        "length", "r_tip", "r_top", "top_flat", "sx", "sy", "lobe3", "phase3", "lobe4",
        "phase4", "bulge", "bulge_dir", "bend", "bend_dir", "stem_length", "stem_radius",
    ):  # fmt: skip
        d[name] = float(getattr(fruit, name))
    return d


def _measurement(mid, res, *, camera, cfl, spec, fruit, metadata, delta_mm, cp_platform,
                 truth_extra=None):  # fmt: skip
    from .. import io

    truth_extra = dict(
        delta_mm=float(delta_mm),
        tip_mm=[float(v) for v in np.asarray(fruit.tip)],
        length_mm=float(fruit.length),
        **(truth_extra or {}),
    )
    truth = io.Truth(
        cutting_point_mm=np.asarray(fruit.cutting_point(delta_mm), float),
        top_centre_mm=np.asarray(fruit.top_centre, float),
        axis=np.asarray(fruit.axis, float),
        cutting_point_platform_mm=cp_platform,
        fruit_id=metadata.get("fruit_id"),
        extra=truth_extra,
    )
    return io.Measurement(
        id=mid,
        ranges_mm=_lidar.ranges_to_mm(res["raw"]),
        angles_rad=spec.angles_rad,
        heights_mm=res["heights_mm"],
        image=res["image"],
        image_height_mm=res["image_height_mm"],
        frames=res["frames"],
        camera=camera,
        camera_from_lidar=(np.asarray(cfl[0], float), np.asarray(cfl[1], float)),
        metadata=metadata,
        truth=truth,
    )


def _check_common(seed, n_fruits, camera_scale, n_jobs):
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError("seed", seed, "expected an integer >= 0")
    if isinstance(n_fruits, bool) or not isinstance(n_fruits, int | np.integer) or n_fruits < 1:
        raise InputError("n_fruits", n_fruits, "expected an integer >= 1")
    if not (isinstance(camera_scale, int | float) and 0.05 <= camera_scale <= 1.0):
        raise InputError("camera_scale", camera_scale, "expected a number in [0.05, 1]")
    if not isinstance(n_jobs, int | np.integer) or n_jobs < 1:
        raise InputError("n_jobs", n_jobs, "expected an integer >= 1")


def _run_parallel(worker, batches, common, n_jobs, progress, desc, total):
    from tqdm.auto import tqdm

    out: list = []
    bar = tqdm(total=total, desc=desc, disable=not progress, unit="meas")
    if n_jobs == 1 or len(batches) == 1:
        for b in batches:
            r = worker(b, common)
            out += r
            bar.update(len(r))
    else:
        from joblib import Parallel, delayed

        par = Parallel(n_jobs=n_jobs, return_as="generator_unordered", backend="loky")
        for r in par(delayed(worker)(b, common) for b in batches):
            out += r
            bar.update(len(r))
    bar.close()
    return out


def _summary(out_dir: Path, results: list, t0: float) -> dict[str, Any]:
    ok = [r for r in results if r.get("status") == "ok"]
    failed = [r for r in results if r.get("status") != "ok"]
    size = sum(p.stat().st_size for p in out_dir.glob("*.mcap"))
    return dict(
        out_dir=str(out_dir),
        n_written=len(ok),
        n_failed=len(failed),
        failed=failed,
        bytes=int(size),
        seconds=round(time.perf_counter() - t0, 2),
    )


# ----------------------------------------------------------------------------------------------
# angle test


def _platform_links(joints_M: np.ndarray, tip: np.ndarray) -> list[Capsule]:
    """The platform's post, links and fruit mount as capsules (stems, kind 3)."""
    base, lower, upper = joints_M
    below = base - np.array([0.0, 0.0, 50.0])
    return [
        Capsule(below, lower, 6.0),
        Capsule(lower, upper, 5.0),
        Capsule(upper, tip + 3.0 * (tip - upper) / max(np.linalg.norm(tip - upper), 1e-9), 2.5),
    ]


def _signed(x: float) -> str:
    """``-45 -> m45``, ``15 -> p15``, ``0 -> p00`` (ids allow no '+')."""
    v = round(float(x))
    return f"{'m' if v < 0 else 'p'}{abs(v):02d}"


def _worker_setup() -> None:
    """In a worker process: JAX's persistent compilation cache, shared by the workers."""
    if not jax.config.jax_compilation_cache_dir:
        cache = Path(os.environ.get("PEPPERJAX_JAX_CACHE", "~/.cache/pepperjax/jax")).expanduser()
        jax.config.update("jax_compilation_cache_dir", str(cache))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


def _rig_draws(rig: _profiles.RigProfile, seed: int, fruit: int, pose: int) -> dict[str, Any]:
    """The profile's random errors of one measurement: per fruit (range bias, mounting) and
    per pose (servos), from their own generators so that they do not move other draws."""
    if rig.is_ideal:
        return dict(servo_deg=(0.0, 0.0), mount_tilt_deg=(0.0, 0.0), mount_shift_mm=0.0,
                    bias_mm=0.0)  # fmt: skip
    rf = np.random.default_rng([int(seed), int(fruit), 91])
    rp = np.random.default_rng([int(seed), int(fruit), int(pose), 92])
    bias_fruit, tilt_x, tilt_z, shift = rf.standard_normal(4)
    sa, sb = rp.standard_normal(2)
    return dict(
        servo_deg=(
            float(rig.servo_bias_deg[0] + rig.servo_sd_deg * sa),
            float(rig.servo_bias_deg[1] + rig.servo_sd_deg * sb),
        ),
        mount_tilt_deg=(
            float(rig.mount_tilt_sd_deg * tilt_x),
            float(rig.mount_tilt_sd_deg * tilt_z),
        ),
        mount_shift_mm=float(rig.mount_shift_mm + rig.mount_shift_sd_mm * shift),
        bias_mm=float(rig.range_bias_mm + rig.range_bias_fruit_sd_mm * bias_fruit),
    )


def _measure_kw(rig: _profiles.RigProfile, err: dict, cfl_true) -> dict[str, Any]:
    """Keywords of :func:`measure` for a rig profile (none for the ideal rig)."""
    if rig.is_ideal:
        return {}
    return dict(
        render_cfl=cfl_true,
        scan_offset_mm=rig.scan_offset_mm,
        register_row_px=rig.registration_row_px,
        errors=_lidar.RangeErrors.from_profile(rig),
        bias_mm=err["bias_mm"],
        slider_sd_mm=float(rig.slider_sd_mm),
    )


@functools.lru_cache(maxsize=4)
def _lab_fruits(lab_seed: int, shapes: str, irregular, n_fruits: int) -> tuple:
    """The angle test's fruits (the lab set, then drawn ones past 10), once per process (a
    worker runs many batches; the fruits are immutable)."""
    fruits = lab_set(lab_seed, shapes, irregular)
    extra_n = max(0, n_fruits - len(fruits))
    if extra_n:
        fruits += sample_population(jax.random.key(lab_seed + 1), extra_n, shapes, irregular)
    return tuple(fruits)


def _angle_worker(tasks: list[dict], common: dict) -> list[dict]:
    from pepperjax import io
    from pepperjax.camera import Camera

    _worker_setup()
    out_dir = Path(common["out_dir"])
    writer = io.DatasetWriter(out_dir)
    camera = Camera.thesis().scaled(common["camera_scale"])
    rig = _profiles.RigProfile.coerce(common["rig"])
    cfl = common["camera_from_lidar"]
    cfl_true = cfl if rig.is_ideal else rig.camera_from_lidar(true=True)
    spec = common["spec"]
    proto = common["protocol"]
    fruits = list(_lab_fruits(common["lab_seed"], rig.fruit_shapes,
                              rig.irregular_fraction, common["n_fruits"]))  # fmt: skip
    params = _rig.PlatformParams.coerce(common["platform"])  # nominal
    params_true = params.misaligned(rig.platform_rot_deg, rig.platform_offset_mm)
    results = []
    for task in tasks:
        fi, a, b, spin = task["fruit"], task["alpha"], task["beta"], task["spin"]
        mid = f"at-f{fi:02d}-a{_signed(a)}-b{_signed(b)}"
        try:
            err = _rig_draws(rig, common["seed"], fi, task["pose"])
            a_true = a + err["servo_deg"][0] if err["servo_deg"][0] else a
            b_true = b + err["servo_deg"][1] if err["servo_deg"][1] else b
            fruit, info_true = _rig.mount_fruit(
                fruits[fi], a_true, b_true, params_true, spin_deg=spin, delta=proto.delta_mm,
                mount_tilt_deg=err["mount_tilt_deg"], mount_shift_mm=err["mount_shift_mm"],
            )  # fmt: skip
            # what the thesis knew: set angles, nominal platform, hand-measured l3
            _, _, info = _rig.fruit_pose(fruits[fi], a, b, params, spin_deg=spin,
                                         delta=proto.delta_mm)  # fmt: skip
            stems = _platform_links(info_true["joints_M"], np.asarray(fruit.tip, float))
            scene = Scene.build([fruit], stems=stems)
            key = jax.random.fold_in(jax.random.fold_in(jax.random.key(common["seed"]), fi),
                                     task["pose"])  # fmt: skip
            centre_z = float((fruit.tip + 0.5 * fruit.length * fruit.axis)[2])
            res = measure(
                scene, 0, key=key, camera=camera, camera_from_lidar=cfl, spec=spec,
                protocol=proto, centre_z_mm=centre_z, **_measure_kw(rig, err, cfl_true),
            )  # fmt: skip
            if res is None:
                results.append(dict(id=mid, status="not registered"))
                continue
            frac = covered_fraction(
                scene.only(fruits=[0]), res["labels"], 0, camera, res["image_height_mm"],
                cfl_true,
            )  # fmt: skip
            # exact truth: the fruit's own cutting point, in the nominal frame P
            cp_p = np.asarray(
                _rig.platform_from_measurement(
                    fruit.cutting_point(proto.delta_mm)[None], res["image_height_mm"], params
                ),
                float,
            )[0]
            pdict = params.as_dict()
            pdict["l3"] = float(info["l3"])
            rig_md = {}
            if not rig.is_ideal:
                ptrue = params_true.as_dict()
                ptrue["l3"] = float(info["l3"] + err["mount_shift_mm"])
                rig_md = dict(
                    rig_profile=_profiles.scene_values(rig.as_dict(), "angle_test"),
                    platform_true=ptrue,
                    alpha_true_deg=float(a_true),
                    beta_true_deg=float(b_true),
                    mount_tilt_deg=[float(v) for v in err["mount_tilt_deg"]],
                    mount_shift_mm=float(err["mount_shift_mm"]),
                    range_bias_mm=float(err["bias_mm"]),
                    camera_from_lidar_true=[
                        np.asarray(cfl_true[0]).tolist(),
                        np.asarray(cfl_true[1]).tolist(),
                    ],
                )
            metadata = dict(
                rig="pepperjax.sim prototype II",
                scenario="angle_test",
                alpha_deg=float(a),
                beta_deg=float(b),
                fruit_id=int(fi),
                seed=int(common["seed"]),
                spin_deg=float(spin),
                occlusion=occlusion_type(frac),
                occlusion_fraction=round(frac, 4),
                touching=False,
                detector="oracle (ground-truth labels)",
                lidar=spec.name,
                camera_scale=float(common["camera_scale"]),
                centroid_px=[float(v) for v in res["centroid_px"]],
                platform=pdict,
                fruit=_fruit_meta(fruits[fi], int(fi)),
                **rig_md,
            )
            eq_3_25 = [float(v) for v in info["cutting_point_platform"]]
            m = _measurement(
                mid, res, camera=camera, cfl=cfl, spec=spec, fruit=fruit, metadata=metadata,
                delta_mm=proto.delta_mm, cp_platform=cp_p,
                truth_extra=dict(cutting_point_platform_eq_3_25_mm=eq_3_25),
            )  # fmt: skip
            t0 = int(common["start_time_ns"]) + task["index"] * _SLOT_NS
            writer.write(m, start_time_ns=t0)
            results.append(dict(id=mid, status="ok"))
        except Exception as e:  # one bad measurement never kills the run
            results.append(dict(id=mid, status=f"error: {type(e).__name__}: {e}"))
    return results


def angle_test(
    out_dir: str | os.PathLike,
    *,
    seed: int = 0,
    n_fruits: int = 10,
    angles_deg: Sequence[float] = (-45, -30, -15, 0, 15, 30, 45),
    camera_scale: float = 0.25,
    lab_seed: int = 0,
    platform: _rig.PlatformParams | dict | None = None,
    spec: _lidar.LidarSpec = _lidar.URG04LX,
    protocol: Protocol = Protocol(),
    camera_from_lidar=None,
    rig: _profiles.RigProfile | str | dict | None = None,
    n_jobs: int = 2,
    progress: bool = True,
) -> dict[str, Any]:
    """The angle test (thesis §3.3.3): each lab fruit on the platform at every (alpha, beta).

    ``rig`` (a :class:`~pepperjax.sim.profiles.RigProfile` or its name; None: ``"ideal"``) sets
    the error sources; ``camera_from_lidar`` (None: the profile's nominal extrinsics) is what
    the measurements record. The true values rendered with go into the metadata.

    ``n_fruits`` x ``len(angles_deg)`` ^ 2 measurements (10 x 7 x 7 = 490 by default), written to
    ``out_dir`` as ``at-fFF-a+AA-b+BB.mcap`` + ``manifest.jsonl``. Angles are Table 3-2's
    (inclinations from the vertical, :mod:`pepperjax.sim.rig`). Each fruit keeps one random spin
    about its axis on the mount for all poses. The camera is the thesis's, scaled by
    ``camera_scale`` (0.25: 320 x 180, so the 490 measurements take under 3 minutes on 2 cores;
    the dataset's CameraInfo is the scaled camera).

    Returns
    -------
    dict
        ``out_dir, n_written, n_failed, failed (list of {id, status}), bytes, seconds``.
    """
    t0 = time.perf_counter()
    _check_common(seed, n_fruits, camera_scale, n_jobs)
    try:
        angles = [float(a) for a in angles_deg]
    except (TypeError, ValueError):
        raise InputError("angles_deg", angles_deg, "expected a list of numbers") from None
    if not angles or any(not (math.isfinite(a) and abs(a) <= 90) for a in angles):
        raise InputError("angles_deg", angles_deg, "expected angles in [-90, 90] degrees")
    params = _rig.PlatformParams.coerce(platform)
    prof = _profiles.RigProfile.coerce(rig)
    if camera_from_lidar is None:
        camera_from_lidar = (
            DEFAULT_CAMERA_FROM_LIDAR if prof.is_ideal else prof.camera_from_lidar()
        )
    rng = np.random.default_rng([int(seed), 25])
    spins = rng.uniform(-180.0, 180.0, size=int(n_fruits))
    tasks = []
    for fi in range(int(n_fruits)):
        pose = 0
        for b in angles:
            for a in angles:
                tasks.append(dict(fruit=fi, alpha=a, beta=b, spin=float(spins[fi]), pose=pose,
                                  index=len(tasks)))
                pose += 1
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    common = dict(
        out_dir=str(out), seed=int(seed), n_fruits=int(n_fruits), camera_scale=float(camera_scale),
        lab_seed=int(lab_seed), platform=params.as_dict(), spec=spec, protocol=protocol,
        camera_from_lidar=camera_from_lidar, start_time_ns=1_700_000_000_000_000_000,
        rig=prof,
    )  # fmt: skip
    n_jobs = int(min(n_jobs, max(1, len(tasks) // 8)))
    per = max(1, min(14, -(-len(tasks) // (4 * n_jobs))))
    batches = [tasks[i : i + per] for i in range(0, len(tasks), per)]
    results = _run_parallel(_angle_worker, batches, common, n_jobs, progress, "angle test",
                            len(tasks))  # fmt: skip
    return _summary(out, results, t0)


# ----------------------------------------------------------------------------------------------
# greenhouse


_N_FRUITS, _N_LEAVES, _N_MAIN_STEMS = 4, 24, 2
_FAR = np.array([0.0, 0.0, -20000.0])


def _rot_tilt(rng: np.random.Generator, max_tilt_deg: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    tilt = np.deg2rad(min(abs(rng.normal(0.0, max_tilt_deg / 2)), max_tilt_deg))
    az = rng.uniform(0, 2 * np.pi)
    spin = rng.uniform(0, 2 * np.pi)
    axis = np.array([-np.sin(az), np.cos(az), 0.0])
    R = (
        Rotation.from_rotvec(axis * tilt).as_matrix()
        @ Rotation.from_rotvec([0, 0, spin]).as_matrix()
    )
    return R  # fmt: skip


def _leaf(rng, centre, normal=None, a=None, b=None) -> Leaf:
    from scipy.spatial.transform import Rotation

    if normal is None:
        R = Rotation.random(random_state=rng).as_matrix()
    else:
        n = np.asarray(normal, float) / np.linalg.norm(normal)
        helper = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0, 0])
        u = np.cross(helper, n)
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        ang = rng.uniform(0, np.pi)
        u, v = np.cos(ang) * u + np.sin(ang) * v, -np.sin(ang) * u + np.cos(ang) * v
        R = np.stack([u, v, n], axis=1)
    a = rng.uniform(40.0, 70.0) if a is None else a
    b = rng.uniform(20.0, 32.0) if b is None else b
    return Leaf(
        np.asarray(centre, float), R, a, b, half_thickness=0.3,
        cu=rng.uniform(-0.012, 0.012), cv=rng.uniform(-0.02, 0.02),
    )  # fmt: skip


def _place(fruit: Fruit, R: np.ndarray, centre: np.ndarray) -> Fruit:
    tip = centre - 0.5 * float(fruit.length) * R[:, 2]
    return fruit.with_pose(R, tip)


def _greenhouse_scene(rng, shapes: list[Fruit], occ_target: float, touch: bool, camera, cfl):
    """One greenhouse scene around a target fruit (index 0); shapes: 4 fruit shapes."""
    xt, yt, zt = rng.uniform(350, 450), rng.uniform(-60, 60), rng.uniform(350, 650)
    target = _place(shapes[0], _rot_tilt(rng, 35.0), np.array([xt, yt, zt]))
    r_t = float(target.max_radius)
    fruits = [target]
    if touch:
        side = rng.choice([-1.0, 1.0])
        r_n = float(shapes[1].max_radius)
        dy = side * (r_t + r_n) * 0.92
        c = np.array([xt + rng.uniform(-10, 10), yt + dy, zt + rng.uniform(-25, 25)])
        fruits.append(_place(shapes[1], _rot_tilt(rng, 20.0), c))
    else:
        fruits.append(shapes[1].with_pose(np.eye(3), _FAR))
    for k in (2, 3):
        side = rng.choice([-1.0, 1.0])
        c = np.array([rng.uniform(380, 650), yt + side * rng.uniform(130, 260),
                      zt + rng.uniform(-200, 200)])  # fmt: skip
        fruits.append(_place(shapes[k], _rot_tilt(rng, 30.0), c))
    stems = []
    for s in range(_N_MAIN_STEMS):
        x = xt + rng.uniform(50, 90) if s == 0 else rng.uniform(450, 700)
        y = (
            yt + rng.uniform(-25, 25)
            if s == 0
            else yt + rng.choice([-1, 1]) * rng.uniform(150, 300)
        )
        stems.append(Capsule([x, y, zt - 700], [x, y, zt + 700], rng.uniform(5.0, 8.0)))
    # background leaves: not in front of the target
    leaves = []
    while len(leaves) < _N_LEAVES - 1:
        c = np.array([rng.uniform(xt - 60, xt + 300), yt + rng.uniform(-320, 320),
                      zt + rng.uniform(-380, 380)])  # fmt: skip
        in_front = (c[0] < xt + r_t + 75) and abs(c[1] - yt) < r_t + 80 and abs(c[2] - zt) < 130
        if in_front:
            continue
        n = np.array([-1.0, 0, 0]) + rng.normal(0, 0.6, 3)
        leaves.append(_leaf(rng, c, normal=n))
    # the occluder (last leaf): between camera and target, shifted to cover ~occ_target of it
    if occ_target <= 0:
        leaves.append(_leaf(rng, _FAR))
        return Scene.build(fruits, leaves, stems), target
    psi = rng.uniform(0, 2 * np.pi)
    u = np.array([0.0, np.cos(psi), np.sin(psi)])
    a, b = rng.uniform(45, 65), rng.uniform(24, 32)
    depth = xt - r_t - rng.uniform(20, 50)
    normal = np.array([-1.0, 0, 0]) + rng.normal(0, 0.25, 3)
    leaves.append(_leaf(rng, np.array([depth, yt, zt]), normal=normal, a=a, b=b))
    scene = Scene.build(fruits, leaves, stems)
    k = _N_LEAVES - 1
    centre0 = np.array([depth, yt, zt])

    def with_offset(sc, d):
        c = scene.leaves.centre.at[k].set(jnp.asarray(centre0 + u * d, jnp.float32))
        import equinox as eqx

        return eqx.tree_at(lambda s: s.leaves.centre, sc, c)

    # bisection on the offset d (covered fraction decreases with d), target + occluder only
    extent = abs(u[1]) * r_t + abs(u[2]) * 0.5 * float(target.length)
    h_reg = zt - _camera_height_offset(cfl)
    pair = scene.only(fruits=[0], leaves=[k])
    alone = scene.only(fruits=[0])
    lo, hi = 0.0, extent + a + 10
    for _ in range(6):
        mid = 0.5 * (lo + hi)
        labels = _labels_of(with_offset(pair, mid), camera, h_reg, cfl)
        f = covered_fraction(alone, labels, 0, camera, h_reg, cfl)
        if f > occ_target:
            lo = mid
        else:
            hi = mid
    return with_offset(scene, 0.5 * (lo + hi)), target


def _greenhouse_worker(tasks: list[dict], common: dict) -> list[dict]:
    from pepperjax import io
    from pepperjax.camera import Camera

    _worker_setup()
    writer = io.DatasetWriter(Path(common["out_dir"]))
    camera = Camera.thesis().scaled(common["camera_scale"])
    occ_camera = Camera.thesis().scaled(min(common["camera_scale"], 0.125))
    cfl = common["camera_from_lidar"]
    rig = _profiles.RigProfile.coerce(common.get("rig"))
    cfl_true = cfl if rig.is_ideal else rig.camera_from_lidar(true=True)
    spec = common["spec"]
    proto = common["protocol"]
    results = []
    for task in tasks:
        i = task["index"]
        mid = f"gh-{i:04d}"
        key = jax.random.fold_in(jax.random.key(common["seed"]), i)
        try:
            res = None
            for attempt in range(5):
                k = jax.random.fold_in(key, attempt)
                bits = np.asarray(jax.random.bits(k, (4,), dtype=jnp.uint32)).tolist()
                rng = np.random.default_rng(bits)
                shapes = sample_population(jax.random.fold_in(k, 1), _N_FRUITS,
                                           rig.fruit_shapes, rig.irregular_fraction)  # fmt: skip
                kind = int(rng.choice(4, p=common["type_weights"]))
                touch = bool(rng.random() < common["p_touch"])
                occ_t = _OCC_TARGET[kind] * (1 + rng.uniform(-0.2, 0.2))
                scene, target = _greenhouse_scene(rng, shapes, occ_t, touch, occ_camera,
                                                  cfl_true)  # fmt: skip
                centre_z = float((target.tip + 0.5 * target.length * target.axis)[2])
                err = _rig_draws(rig, common["seed"], i, attempt)
                kw = _measure_kw(rig, err, cfl_true)
                if rig.greenhouse_scan_sd_mm:  # own generator: the other draws stay as they were
                    z = np.random.default_rng([int(common["seed"]), i, attempt, 95])
                    kw["scan_shift_mm"] = float(rig.greenhouse_scan_sd_mm * z.standard_normal())
                res = measure(
                    scene, 0, key=jax.random.fold_in(k, 2), camera=camera, camera_from_lidar=cfl,
                    spec=spec, protocol=proto, centre_z_mm=centre_z, **kw,
                )  # fmt: skip
                if res is not None:
                    break
            if res is None:
                results.append(dict(id=mid, status="not registered"))
                continue
            frac = covered_fraction(
                scene.only(fruits=[0]), res["labels"], 0, camera, res["image_height_mm"],
                cfl_true,
            )  # fmt: skip
            rig_md = {}
            if not rig.is_ideal:
                rig_md = dict(
                    rig_profile=rig.as_dict(),
                    range_bias_mm=float(err["bias_mm"]),
                    camera_from_lidar_true=[
                        np.asarray(cfl_true[0]).tolist(),
                        np.asarray(cfl_true[1]).tolist(),
                    ],
                )
                if "scan_shift_mm" in kw:
                    rig_md["scan_shift_mm"] = kw["scan_shift_mm"]
            metadata = dict(
                rig="pepperjax.sim prototype II",
                scenario="greenhouse",
                fruit_id=mid,
                seed=int(common["seed"]),
                occlusion=occlusion_type(frac),
                occlusion_fraction=round(frac, 4),
                occlusion_intended=OCCLUSION_TYPES[kind],
                touching=touch,
                attempt=attempt,
                detector="oracle (ground-truth labels)",
                lidar=spec.name,
                camera_scale=float(common["camera_scale"]),
                centroid_px=[float(v) for v in res["centroid_px"]],
                fruit=_fruit_meta(shapes[0], mid),
                **rig_md,
            )
            m = _measurement(
                mid, res, camera=camera, cfl=cfl, spec=spec, fruit=target, metadata=metadata,
                delta_mm=proto.delta_mm, cp_platform=None,
            )  # fmt: skip
            writer.write(m, start_time_ns=int(common["start_time_ns"]) + i * _SLOT_NS)
            results.append(dict(id=mid, status="ok"))
        except Exception as e:  # one bad measurement never kills the run
            results.append(dict(id=mid, status=f"error: {type(e).__name__}: {e}"))
    return results


def greenhouse(
    out_dir: str | os.PathLike,
    *,
    seed: int = 0,
    n_fruits: int = 40,
    camera_scale: float = 0.5,
    type_weights: Sequence[float] = (0.25, 0.25, 0.25, 0.25),
    p_touch: float = 0.2,
    spec: _lidar.LidarSpec = _lidar.URG04LX,
    protocol: Protocol = Protocol(),
    camera_from_lidar=None,
    rig: _profiles.RigProfile | str | dict | None = None,
    n_jobs: int = 2,
    progress: bool = True,
) -> dict[str, Any]:
    """Greenhouse scenes (thesis §3.3.3): one measurement per target fruit, ``gh-NNNN.mcap``.

    ``rig`` sets the error sources as in :func:`angle_test` (its LIDAR, extrinsics, protocol
    and shape sources; the platform ones do not apply), and its greenhouse-only ones
    (``greenhouse_scan_sd_mm``: the scan window off its registered place); None: ``"ideal"``.

    Each scene: the target fruit hanging at a random inclination (half-normal, <= 35 deg) 350-450
    mm in front of the rig, sometimes (``p_touch``) a second fruit touching it, two more fruits
    to the sides, two plant stems, 23 background leaves kept out of the line of sight and one
    occluding leaf between camera and target, shifted (bisection on a low-resolution ray cast)
    to cover about 0, 10, 30 or 60 % of the target (type drawn with ``type_weights``). The
    stored ``occlusion`` / ``occlusion_fraction`` are *measured* in the registration frame by
    ray casting (1 - visible target pixels / target pixels with nothing else in the scene);
    ``occlusion_intended`` is the drawn type. A scene whose target is never registered is
    redrawn (up to 5 times).
    """
    t0 = time.perf_counter()
    _check_common(seed, n_fruits, camera_scale, n_jobs)
    w = np.asarray(type_weights, float)
    if w.shape != (4,) or np.any(w < 0) or w.sum() <= 0:
        raise InputError("type_weights", type_weights, "expected 4 weights >= 0 (types I-IV)")
    if not 0 <= p_touch <= 1:
        raise InputError("p_touch", p_touch, "expected a probability")
    prof = _profiles.RigProfile.coerce(rig)
    if camera_from_lidar is None:
        camera_from_lidar = (
            DEFAULT_CAMERA_FROM_LIDAR if prof.is_ideal else prof.camera_from_lidar()
        )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tasks = [dict(index=i) for i in range(int(n_fruits))]
    common = dict(
        out_dir=str(out), seed=int(seed), camera_scale=float(camera_scale),
        type_weights=(w / w.sum()).tolist(), p_touch=float(p_touch), spec=spec,
        protocol=protocol, camera_from_lidar=camera_from_lidar,
        start_time_ns=1_700_000_000_000_000_000, rig=prof,
    )  # fmt: skip
    n_jobs = int(min(n_jobs, max(1, len(tasks) // 4)))
    per = max(1, min(8, -(-len(tasks) // (4 * n_jobs))))
    batches = [tasks[i : i + per] for i in range(0, len(tasks), per)]
    results = _run_parallel(_greenhouse_worker, batches, common, n_jobs, progress, "greenhouse",
                            len(tasks))  # fmt: skip
    return _summary(out, results, t0)


def _asdict(p: Protocol) -> dict:
    return asdict(p)
