"""Config sections of the data sources -> checked library arguments: ``pepperjax simulate``
(:func:`pepperjax.sim.scenes.angle_test` / ``greenhouse``), ``pepperjax acquire``
(:func:`pepperjax.devices.acquire`) and the piezo twin's sensor (``pepperjax piezo``). Every
wrong value raises a :class:`pepperjax.ConfigError` naming its key."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from .._errors import ConfigError
from ._checks import array, boolean, integer, number, numbers

__all__ = ["acquire_settings", "piezo_spec", "simulate_settings"]

_LIDARS = ("URG-04LX", "URG-04LX-UG01")
_ANGLES = [-45.0, -30.0, -15.0, 0.0, 15.0, 30.0, 45.0]


def _out_dir(value: Any) -> str:
    if not isinstance(value, str) or not value or value == "???":
        raise ConfigError("out_dir", value, "expected a folder path")
    return value


def simulate_settings(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments of :func:`pepperjax.sim.scenes.angle_test` / ``greenhouse`` from a
    composed ``simulate`` config (plain mapping), plus ``scenario`` (its name) and ``out_dir``."""
    from ..sim import lidar

    scen = cfg.get("scenario")
    if scen is None:
        raise ConfigError("scenario", None, "missing: pepperjax simulate angle_test|greenhouse")
    name = scen.get("name")
    if name == "prototype1":  # Prototype I's tests, checked by their simulator
        from ..sim.prototype1 import simulate_settings as prototype1_settings

        return prototype1_settings(cfg)
    if name not in ("angle_test", "greenhouse"):
        raise ConfigError("scenario.name", name, "expected angle_test, greenhouse or prototype1")
    out_dir = _out_dir(cfg.get("out_dir"))
    n_fruits, key = cfg.get("n_fruits"), "n_fruits"
    if n_fruits is None:
        n_fruits, key = scen.get("n_fruits", 10), "scenario.n_fruits"
    spec_name = scen.get("lidar", "URG-04LX")
    if spec_name not in _LIDARS:
        raise ConfigError("scenario.lidar", spec_name, f"expected one of {list(_LIDARS)}")
    kw: dict[str, Any] = dict(
        seed=integer("seed", cfg.get("seed", 0), 0),
        n_fruits=integer(key, n_fruits, 1),
        camera_scale=number("scenario.camera_scale", scen.get("camera_scale", 0.25), 0.05, 1.0),
        spec=lidar.URG04LX if spec_name == "URG-04LX" else lidar.URG04LX_UG01,
        n_jobs=integer("n_jobs", cfg.get("n_jobs", 2), 1),
        progress=boolean("progress", cfg.get("progress", True)),
    )
    if name == "angle_test":
        angles = numbers("angles_deg", cfg.get("angles_deg", _ANGLES))
        for i, a in enumerate(angles):
            if abs(a) > 90:
                raise ConfigError(f"angles_deg[{i}]", a, "expected an angle in [-90, 90] degrees")
        kw["angles_deg"] = tuple(angles)
        kw["lab_seed"] = integer("scenario.lab_seed", scen.get("lab_seed", 0) or 0, 0)
    else:
        w = numbers("scenario.type_weights", scen.get("type_weights") or [1, 1, 1, 1], 4)
        if any(v < 0 for v in w) or sum(w) <= 0:
            raise ConfigError("scenario.type_weights", w, "expected 4 weights >= 0, not all 0")
        kw["type_weights"] = tuple(w)
        p_touch = scen.get("p_touch")
        kw["p_touch"] = number("scenario.p_touch", 0.2 if p_touch is None else p_touch, 0.0, 1.0)
    return dict(scenario=name, out_dir=out_dir, **kw)


def acquire_settings(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments of :func:`pepperjax.devices.acquire` (plus ``out_dir``) from a
    composed ``acquire`` config (plain mapping)."""
    from ..devices import RigConfig
    from ..protocol import Protocol

    out_dir = _out_dir(cfg.get("out_dir"))
    dev = cfg.get("devices") or {}
    kind = dev.get("kind")
    if kind not in ("twin", "real"):
        raise ConfigError("devices.kind", kind, "expected twin or real (devices=twin|real)")
    n = cfg.get("n_targets")
    n_targets = None if n is None else integer("n_targets", n, 1, 50)
    rig = cfg.get("nominal") or {}
    cfl = rig.get("camera_from_lidar") or {}
    R = array("nominal.camera_from_lidar.R", cfl.get("R"), (3, 3))
    t = array("nominal.camera_from_lidar.t", cfl.get("t"), (3,))
    p = cfg.get("protocol") or {}
    proto = Protocol(
        search_step_mm=number("protocol.search_step_mm", p.get("search_step_mm", 10.0), 0.1, 500),
        slice_half_range_mm=number(
            "protocol.slice_half_range_mm", p.get("slice_half_range_mm", 50.0), 0, 500
        ),
        slice_step_mm=number("protocol.slice_step_mm", p.get("slice_step_mm", 2.0), 0.1, 100),
    )
    kw_cfg: dict[str, Any] = dict(
        protocol=proto, retries=integer("protocol.retries", p.get("retries", 3), 0, 20)
    )
    search = p.get("search_mm")
    if search is not None:
        lo, hi = array("protocol.search_mm", search, (2,))
        kw_cfg["search_mm"] = (float(lo), float(hi))
    try:
        config = RigConfig(**kw_cfg)
    except Exception as e:  # an InputError naming the field
        raise ConfigError("protocol", kw_cfg, str(e)) from e
    out: dict[str, Any] = dict(
        out_dir=out_dir,
        devices=kind,
        n_targets=n_targets,
        seed=integer("seed", cfg.get("seed", 0), 0, 2**31),
        config=config,
        camera_scale=number("nominal.camera_scale", rig.get("camera_scale", 0.1), 0.05, 1.0),
        camera_from_lidar=(R, t),
        timeout_s=number("devices.timeout_s", dev.get("timeout_s", 2.0), 0.01, 600),
        progress=bool(cfg.get("progress", True)),
    )
    if kind == "twin":
        out["true_offset_mm"] = array(
            "devices.true_offset_mm", dev.get("true_offset_mm", [0, 0, 0]), (3,)
        )
        if n_targets is None:
            raise ConfigError("n_targets", None, "the twin needs a number of fruits")
    else:
        out["ports"] = dict(dev.get("ports") or {})
        out["baudrate"] = integer("devices.baudrate", dev.get("baudrate", 115200), 1, 10**7)
    return out


def piezo_spec(section: Mapping[str, Any] | None) -> Any:
    """The piezo twin's :class:`pepperjax.sim.piezo.PiezoSpec`, defaults overridden by the
    ``sensor`` section (numbers, or lists of numbers for the per-mode fields)."""
    from ..sim import piezo as sp

    fields = set(sp.PiezoSpec.__dataclass_fields__) - {"modes", "samples_per_packet", "adc_bits"}
    kw: dict[str, Any] = {}
    for k, v in (section or {}).items():
        if k not in fields:
            raise ConfigError(f"sensor.{k}", v, f"unknown; one of {sorted(fields)}")
        if isinstance(v, list | tuple):
            kw[k] = tuple(number(f"sensor.{k}[{i}]", x) for i, x in enumerate(v))
        elif isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f"sensor.{k}", v, "expected a number")
        else:
            kw[k] = float(v)
    return sp.PiezoSpec(**kw)
