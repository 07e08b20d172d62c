"""Composed configs (plain mappings) -> library objects: the one conversion point of the apps.

The apps hand over ``OmegaConf.to_container(cfg, resolve=True)``, a plain nested ``dict``; a
``DictConfig`` works too (it is a mapping), but nothing here depends on it. Types and known keys
were checked by Hydra against :mod:`pepperjax.config.schema` when the config was composed; ranges
are checked here, each with a :class:`pepperjax.ConfigError` naming the key. ``_target_`` nodes
(the fruit model, the CPD strategies, the posterior method) are built by
``hydra.utils.instantiate``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from .._errors import ConfigError, InputError
from ..pipeline import CloudParams, CPDParams, PipelineConfig
from ._checks import integer, number

__all__ = [
    "cpd_strategies",
    "dataset_path",
    "fruit_model",
    "instantiate",
    "methods_of",
    "pipeline_config",
    "posterior_settings",
    "to_plain",
    "vision_params",
]

_MISSING = object()


def to_plain(cfg: Any) -> Any:
    """A plain ``dict``/``list`` copy of an OmegaConf config, interpolations resolved (what the
    functions here expect); anything else is returned as it is."""
    from omegaconf import OmegaConf

    if OmegaConf.is_config(cfg):
        return OmegaConf.to_container(cfg, resolve=True)
    return cfg


def _get(section: Mapping[str, Any] | None, key: str, where: str, default: Any = _MISSING) -> Any:
    """``section[key]``; a missing key without a default is a ConfigError naming ``where.key``."""
    if section is not None and key in section:
        return section[key]
    if default is _MISSING:
        raise ConfigError(f"{where}.{key}".lstrip("."), None, "missing")
    return default


def _num(section: str, key: str, value: Any, kind: type, lo: float | None = None) -> Any:
    name = f"{section}.{key}".lstrip(".")
    lo_ = -math.inf if lo is None else lo
    return integer(name, value, lo_) if kind is int else number(name, value, lo_)


def _as_config_error(section: str, exc: InputError) -> ConfigError:
    """A library :class:`InputError` named as the config key under ``section``."""
    field = str(exc.field)
    key = field if field.startswith(f"{section}.") else f"{section}.{field}"
    return ConfigError(key, exc.value, exc.why)


def instantiate(node: Mapping[str, Any], where: str, **kwargs: Any) -> Any:
    """The object a ``_target_`` node describes (``hydra.utils.instantiate``), errors named as
    the config key ``where``."""
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate as _instantiate

    if "_target_" not in node:
        raise ConfigError(f"{where}._target_", None, "missing")
    try:
        return _instantiate(dict(node), **kwargs)
    except InstantiationException as exc:  # say why: the target's own error when it raised one
        cause = exc.__cause__
        if isinstance(cause, InputError):
            raise _as_config_error(where, cause) from None
        why = str(cause) if cause is not None else str(exc).splitlines()[0]
        raise ConfigError(where, node["_target_"], why) from None


def cpd_strategies(section: Mapping[str, Any]) -> tuple[Any, ...]:
    """The M-steps of ``cpd.strategies`` (name -> ``_target_`` node, e.g. ``rigid:
    {_target_: pepperjax.cpd.Rigid}``); each key must be its strategy's ``name``. Without the
    section: affine and rigid."""
    from ..cpd import MStep

    nodes = section.get("strategies")
    if not nodes:
        return CPDParams().strategies
    out = []
    for name, node in nodes.items():
        s = instantiate(node, f"cpd.strategies.{name}")
        if not isinstance(s, MStep):
            raise ConfigError(f"cpd.strategies.{name}", node.get("_target_"),
                              "expected a pepperjax.cpd.MStep")  # fmt: skip
        if s.name != name:
            raise ConfigError(f"cpd.strategies.{name}", s.name, f"the M-step is named {s.name!r}")
        out.append(s)
    return tuple(out)


def posterior_settings(section: Mapping[str, Any] | None) -> Any:
    """The :class:`pepperjax.posterior.PosteriorSettings` of a ``posterior`` section, or None
    without one. ``method`` is a ``_target_`` node building the strategy (``{_target_:
    pepperjax.posterior.Laplace, max_steps: 256}``) or a name (``laplace``, ``emcee``, ``none``,
    with the strategy's fields under that key); the other keys are read by
    :meth:`PosteriorSettings.from_config`."""
    import dataclasses

    from ..posterior import Emcee, Laplace, PosteriorSettings

    if not section:
        return None
    c = dict(section)
    node = c.get("method")
    if not isinstance(node, Mapping):
        return _posterior_from_config(PosteriorSettings, c)
    method = instantiate(node, "posterior.method")
    if not isinstance(method, Laplace | Emcee):
        raise ConfigError("posterior.method", node.get("_target_"),
                          "expected pepperjax.posterior.Laplace or Emcee")  # fmt: skip
    settings = _posterior_from_config(PosteriorSettings, {**c, "method": "none"})
    return dataclasses.replace(settings, method=method)


def _posterior_from_config(cls: Any, c: dict[str, Any]) -> Any:
    try:
        return cls.from_config(c)
    except InputError as exc:  # the library's check, named as the config key
        raise _as_config_error("posterior", exc) from None


def methods_of(cfg: Mapping[str, Any]) -> list[str]:
    """``cpd.method`` as a list: ``both`` -> ``["affine", "rigid"]`` (the thesis's comparison),
    ``all`` -> every name of ``cpd.strategies``."""
    p = _get(cfg, "cpd", "")
    m = str(_get(p, "method", "cpd"))
    names = sorted(p.get("strategies") or CPDParams().names)
    if m == "both":
        return ["affine", "rigid"]
    if m == "all":
        return names
    if m not in names:
        raise ConfigError("cpd.method", m, f"expected both, all or one of {names}")
    return [m]


def vision_params(section: Mapping[str, Any] | None) -> Any:
    """``pepperjax.vision.VisionParams`` from the ``vision`` config group."""
    from .. import vision

    values = dict(section or {})
    known = set(getattr(vision.VisionParams, "__dataclass_fields__", {}))
    unknown = sorted(set(values) - known)
    if unknown:
        raise ConfigError(
            f"vision.{unknown[0]}", values[unknown[0]], f"unknown key; known: {sorted(known)}"
        )
    try:
        return vision.VisionParams(**values)
    except InputError as exc:  # the library's check, named as the config key
        raise _as_config_error("vision", exc) from None


_PIPELINE_KEYS = ("grid", "delta")  # model.grid, model.delta: pipeline settings beside the shape


def fruit_model(section: Mapping[str, Any] | None) -> Any:
    """The fruit model of the ``model`` group (its ``_target_``: ``TruncatedCone``,
    ``HalfEllipsoid``, ...). Every scalar setting must be a finite number; its range is the
    model's own check (dimensions > 0 mm; switches such as ``extent_sd_mm`` may be 0), raised
    as a :class:`ConfigError` named ``model.<key>``."""
    values = {k: v for k, v in (section or {}).items() if k not in _PIPELINE_KEYS}
    if "_target_" not in values:
        raise ConfigError("model._target_", None, "missing: choose model=cone|half_ellipsoid")
    for key, v in values.items():
        if not key.startswith("_") and not isinstance(v, (Mapping, list, tuple)) and v is not None:
            _num("model", key, v, float)
    return instantiate(values, "model")


def pipeline_config(cfg: Mapping[str, Any], method: str | None = None) -> PipelineConfig:
    """A :class:`~pepperjax.pipeline.PipelineConfig` from a composed estimate-like config (the
    sections ``vision``, ``cloud``, ``model``, ``cpd``, and ``seed``); ``method`` overrides
    ``cpd.method`` (which may be ``both``)."""
    c, m, p = (_get(cfg, k, "") for k in ("cloud", "model", "cpd"))
    db = _get(c, "dbscan", "cloud")
    cloud = CloudParams(
        depth_mm=tuple(float(v) for v in _get(c, "depth_mm", "cloud")),
        lateral_mm=tuple(float(v) for v in _get(c, "lateral_mm", "cloud")),
        segment_mode=str(_get(c, "segment_mode", "cloud")),
        eps_mm=_num("cloud.dbscan", "eps", _get(db, "eps", "cloud.dbscan"), float, 1e-9),
        min_pts=_num("cloud.dbscan", "min_pts", _get(db, "min_pts", "cloud.dbscan"), int, 1),
        min_points=_num("cloud", "min_points", _get(c, "min_points", "cloud"), int, 3),
        split_ratio=_num("cloud", "split_ratio", _get(c, "split_ratio", "cloud"), float, 0.0),
        merged_width_mm=_num(
            "cloud", "merged_width_mm", _get(c, "merged_width_mm", "cloud"), float, 1.0
        ),
        interpolation=str(_get(c, "interpolation", "cloud")),
        equalize=str(_get(c, "equalize", "cloud")),
    )
    if cloud.segment_mode not in ("mask", "bbox"):
        raise ConfigError("cloud.segment_mode", cloud.segment_mode, "expected mask or bbox")
    if cloud.equalize not in ("mask", "delete"):
        raise ConfigError("cloud.equalize", cloud.equalize, "expected mask or delete")
    model = fruit_model(m)
    methods = methods_of(cfg)
    cpd = CPDParams(
        method=method or methods[0],
        w=_num("cpd", "w", _get(p, "w", "cpd"), float, 0.0),
        max_iter=_num("cpd", "max_iter", _get(p, "max_iter", "cpd"), int, 1),
        tol=_num("cpd", "tol", _get(p, "tol", "cpd"), float, 0.0),
        strategies=cpd_strategies(p),
        coarse_stride=_num("cpd", "coarse_stride", _get(p, "coarse_stride", "cpd", 1), int, 1),
        coarse_iter=_num("cpd", "coarse_iter", _get(p, "coarse_iter", "cpd", 0), int, 0),
    )
    if not cpd.w < 1.0:
        raise ConfigError("cpd.w", cpd.w, "must be in [0, 1)")
    return PipelineConfig(
        vision=_with_glare_limit(
            _with_registration_row(vision_params(_get(cfg, "vision", "", None)), cfg), cfg
        ),
        cloud=cloud,
        cpd=cpd,
        model=model,
        grid=_num("model", "grid", _get(m, "grid", "model"), int, 4),
        delta_mm=_num("model", "delta", _get(m, "delta", "model"), float),
        seed=_num("", "seed", _get(cfg, "seed", "", 0), int),
    )


def _with_registration_row(params: Any, cfg: Mapping[str, Any]) -> Any:
    """``vision.centre_row_px`` unset: the rig profile's nominal registration row (a setting of
    the acquisition's code that the estimator shares, like the nominal extrinsics; rig=thesis:
    360), else unchanged (the camera's ``cc_y``)."""
    rig = cfg.get("rig") if isinstance(cfg, Mapping) else None
    if params.centre_row_px is not None or not rig:
        return params
    from ..sim import profiles

    row = profiles.from_config(dict(rig)).registration_row_px
    return params if row is None else dataclasses.replace(params, centre_row_px=float(row))


# vision.hotspot_max_area unset: the largest glare region the estimator fills on every rig but the
# thesis's (px at 1280 x 720; larger: a leaf overexposed by the LED). Chosen on the training
# greenhouse seeds by the misses it removes; above the largest glare of the angle test (9552 px).
TWIN_HOTSPOT_MAX_AREA = 12000


def _with_glare_limit(params: Any, cfg: Mapping[str, Any]) -> Any:
    """``vision.hotspot_max_area`` unset: every glare region filled for rig=thesis (the thesis's
    recognition chain), else :data:`TWIN_HOTSPOT_MAX_AREA`; ``inf`` fills every region on any
    rig."""
    if params.hotspot_max_area is not None:
        return params
    rig = cfg.get("rig") if isinstance(cfg, Mapping) else None
    if rig is not None and str(dict(rig).get("name", "ideal")) == "thesis":
        return params
    return dataclasses.replace(params, hotspot_max_area=TWIN_HOTSPOT_MAX_AREA)


def _launch_dir() -> Path:
    """The folder the command was started in (Hydra may have changed into its run folder)."""
    try:
        from hydra.utils import get_original_cwd

        return Path(get_original_cwd())
    except (ImportError, ValueError):  # not inside a Hydra run
        return Path.cwd()


def dataset_path(
    section: Mapping[str, Any], *, log: Any = print, rig: Mapping[str, Any] | None = None
) -> Path:
    """The dataset folder of a ``dataset`` section: its ``path`` (relative to the folder the
    command was launched in), or the built-in simulated set ``name`` (generated once, cached in
    ``cache_dir``) of the rig profile ``rig`` (a ``rig`` section; None: the ideal rig)."""
    from ..sim import profiles
    from ..sim.builtin import builtin_dataset

    if section.get("path"):
        path = Path(str(section["path"])).expanduser()
        if not path.is_absolute():
            path = _launch_dir() / path
        if not path.exists():
            raise ConfigError("dataset.path", str(path), "no such folder")
        return path
    angles = section.get("angles_deg")
    weights = section.get("type_weights")  # greenhouse only; absent/null: the scene default
    extra = {} if weights is None else {"type_weights": [float(w) for w in weights]}
    name = str(_get(section, "name", "dataset"))
    return builtin_dataset(
        name,
        seed=_num("dataset", "seed", _get(section, "seed", "dataset"), int),
        n_fruits=_num("dataset", "n_fruits", _get(section, "n_fruits", "dataset"), int, 1),
        angles_deg=None if angles is None else [float(a) for a in angles],
        cache_dir=str(_get(section, "cache_dir", "dataset")),
        log=log,
        **profiles.dataset_options(
            profiles.from_config(None if rig is None else dict(rig)), scene=name
        ),
        **extra,
    )
