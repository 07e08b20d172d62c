"""Decisions from the stem posterior, its settings, and the columns ``pepperjax estimate``
writes."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .._errors import InputError
from .._status import Status
from ..cpd import CPDResult
from ..geometry import Transform
from ..pipeline import PoseEstimate
from ._discrepancy import Discrepancy, ScaleModel, discrepancy_from_config
from ._evidence import FEATURES, FitContext
from ._methods import Emcee, Laplace, stem_posterior
from ._miss import MissModel
from ._model import ModelOptions, StemPrior
from ._result import StemPosterior

__all__ = ["PosteriorSettings", "needs_touch_check", "platform_of", "posterior_columns"]

COV_COLUMNS = ("cp_cov_xx", "cp_cov_xy", "cp_cov_xz", "cp_cov_yy", "cp_cov_yz", "cp_cov_zz")
_IJ = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def needs_touch_check(
    posterior: StemPosterior, threshold: float = 0.9, rule: MissModel | None = None
) -> bool:
    """True when the cut may miss: ``P(capture) < threshold``, or with a ``rule`` (a
    :class:`~pepperjax.posterior.MissModel` on the posterior's evidence features)
    ``P(miss) > rule.threshold``.

    The robot should then verify the stem with the piezo touch sensor or rescan (thesis §3.3.5:
    the computed cutting point is "a good first guess" for the end effector's sensors). A
    posterior whose diagnostics are not ``ok`` always asks for a check. The shipped rule and
    threshold are the expected-cost choices on training scenes
    (:func:`pepperjax.posterior.calibration.choose_threshold`, ``choose_miss_threshold``).
    """
    if not 0.0 < threshold <= 1.0:
        raise InputError("threshold", threshold, "must be in (0, 1]")
    if not posterior.diagnostics.ok:
        return True
    if rule is not None:
        x = np.asarray(posterior.features, float)[[FEATURES.index(n) for n in rule.features]]
        return bool(rule.needs_check(x))
    return bool(posterior.p_capture < threshold)


@dataclasses.dataclass(frozen=True)
class PosteriorSettings:
    """Everything a posterior run needs besides the data (``configs/posterior/*.yaml``).

    Attributes
    ----------
    method : Laplace, Emcee or None
        The strategy; None writes no posterior.
    capture_radius_mm, threshold : float
        P(capture) radius and the touch-check threshold on it.
    threshold_by_method : mapping of CPD method -> float
        Thresholds chosen per CPD method (by ``pepperjax calibration``); ``threshold`` for any
        other.
    touch_rule : mapping of CPD method -> MissModel
        The touch-check rule per CPD method (``P(miss) > its threshold``, fitted by
        ``pepperjax calibration``); a method without one uses the P(capture) threshold.
    rig : str, optional
        The rig profile (``configs/rig/``) the terms were fitted for: fitted terms do not carry
        over between profiles (``configs/posterior/laplace.yaml``: ideal,
        ``laplace_thesis.yaml``: thesis).
    options, prior
        :class:`ModelOptions`, :class:`StemPrior`.
    discrepancy : mapping of CPD method -> term
        The discrepancy per CPD method (``"rigid"``, ``"affine"``); ``"default"`` for any other.
    seed : int
    """

    method: Laplace | Emcee | None = dataclasses.field(default_factory=Laplace)
    capture_radius_mm: float = 15.0
    threshold: float = 0.9
    options: ModelOptions = dataclasses.field(default_factory=ModelOptions)
    prior: StemPrior = dataclasses.field(default_factory=StemPrior)
    discrepancy: Mapping[str, Discrepancy | ScaleModel] = dataclasses.field(
        default_factory=lambda: {"default": Discrepancy()}
    )
    seed: int = 0
    threshold_by_method: Mapping[str, float] = dataclasses.field(default_factory=dict)
    touch_rule: Mapping[str, MissModel] = dataclasses.field(default_factory=dict)
    rig: str | None = None

    def __post_init__(self):
        for name, th in [("threshold", self.threshold), *self.threshold_by_method.items()]:
            if not 0.0 < float(th) <= 1.0:
                raise InputError(f"threshold ({name})", th, "must be in (0, 1]")
        if not self.capture_radius_mm > 0:
            raise InputError("capture_radius_mm", self.capture_radius_mm, "must be > 0 mm")

    def threshold_for(self, cpd_method: str) -> float:
        return float(self.threshold_by_method.get(cpd_method, self.threshold))

    def rule_for(self, cpd_method: str) -> MissModel | None:
        return self.touch_rule.get(cpd_method)

    def discrepancy_for(self, cpd_method: str) -> Discrepancy | ScaleModel:
        d = self.discrepancy
        return d.get(cpd_method, d.get("default", Discrepancy()))

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any] | None) -> PosteriorSettings:
        """From a plain mapping (a ``configs/posterior/*.yaml`` as containers). Keys: ``method``
        (``laplace``/``emcee``/``none``), ``laplace``/``emcee`` (the strategy's fields),
        ``capture_radius_mm``, ``threshold``, ``threshold_by_method``, ``options``, ``prior``,
        ``discrepancy`` (a term, or CPD method -> term: ``kind: constant`` with ``bias_mm,
        std_mm`` or ``kind: scale_model`` with the fields of :class:`ScaleModel`), ``seed``,
        ``touch_rule`` (CPD method -> the fields of :class:`MissModel`), ``rig`` (the rig
        profile the terms were fitted for)."""
        c = dict(cfg or {})
        name = str(c.get("method", "laplace"))
        try:
            if name == "laplace":
                method = Laplace(**dict(c.get("laplace") or {}))
            elif name == "emcee":
                method = Emcee(**dict(c.get("emcee") or {}))
            elif name == "none":
                method = None
            else:
                raise InputError("posterior.method", name, "must be laplace, emcee or none")
            d = dict(c.get("discrepancy") or {})
            if "kind" in d or "bias_mm" in d or not d:
                discs = {"default": discrepancy_from_config(d)}
            else:
                discs = {k: discrepancy_from_config(v) for k, v in d.items()}
            return cls(
                method=method,
                capture_radius_mm=float(c.get("capture_radius_mm", 15.0)),
                threshold=float(c.get("threshold", 0.9)),
                options=ModelOptions(**dict(c.get("options") or {})),
                prior=StemPrior(**dict(c.get("prior") or {})),
                discrepancy=discs,
                seed=int(c.get("seed", 0)),
                threshold_by_method={
                    str(k): float(v) for k, v in dict(c.get("threshold_by_method") or {}).items()
                },
                touch_rule={
                    str(k): MissModel.from_config(v)
                    for k, v in dict(c.get("touch_rule") or {}).items()
                },
                rig=None if c.get("rig") is None else str(c.get("rig")),
            )
        except TypeError as err:
            raise InputError("posterior", sorted(c), f"unknown setting: {err}") from err


def platform_of(measurement: Any) -> Any:
    """The M -> P transform of an angle-test measurement (its metadata's ``platform``, eq. 3-26),
    as a JAX-traceable callable on (N, 3) points; None when it has none."""
    md = dict(getattr(measurement, "metadata", None) or {})
    if "platform" not in md:
        return None
    from ..frames import platform_from_measurement

    params = md["platform"]
    return lambda pts: platform_from_measurement(pts, None, params)


def context_of(estimate: PoseEstimate) -> FitContext:
    """The pipeline's counts, DBSCAN flags and scene checks of an estimate."""
    return FitContext(
        n_segment=int(estimate.n_segment),
        n_cluster=int(estimate.n_cluster),
        split=estimate.status == Status.DBSCAN_SPLIT,
        merged=estimate.status == Status.DBSCAN_MERGED,
        free_top=float(getattr(estimate, "free_top", math.nan)),
        seg_cover=float(getattr(estimate, "seg_cover", math.nan)),
    )


def reference_of(estimate: PoseEstimate) -> Transform | None:
    """The registration of an estimate (its CPD result's transform), or None."""
    return estimate.result.transform if isinstance(estimate.result, CPDResult) else None


def posterior_of(
    estimate: PoseEstimate,
    settings: PosteriorSettings,
    *,
    platform: Any = None,
    model: Any = None,
) -> StemPosterior:
    """The configured posterior of one fitted estimate (its CPD result as the reference)."""
    if settings.method is None:
        raise InputError("posterior.method", "none", "no posterior method configured")
    if hasattr(model, "stem_posterior"):  # a model with its own posterior (pepperjax.shapes)
        return model.stem_posterior(estimate, settings, platform=platform)
    return stem_posterior(
        estimate.points,
        reference_of(estimate),
        method=settings.method,
        model=model,
        prior=settings.prior,
        options=settings.options,
        discrepancy=settings.discrepancy_for(estimate.method),
        context=context_of(estimate),
        point_estimate=estimate.cutting_point,
        capture_radius=settings.capture_radius_mm,
        platform=platform,
        seed=settings.seed,
    )


def posterior_columns(
    estimate: PoseEstimate,
    measurement: Any = None,
    settings: PosteriorSettings | Mapping[str, Any] | None = None,
    *,
    platform: Any = None,
    model: Any = None,
) -> dict[str, Any]:
    """The ``results.parquet`` columns of the stem posterior of one estimate.

    ``cp_cov_xx, cp_cov_xy, cp_cov_xz, cp_cov_yy, cp_cov_yz, cp_cov_zz`` (mm^2, in the platform
    frame P when a transform M -> P is given or the measurement is an angle test, else in M),
    ``cp_cov_frame`` (``"P"``/``"M"``), ``cp_std_x/y/z`` (mm), ``p_capture``,
    ``needs_touch_check``, ``posterior_status``. A fruit without a fit or points, or whose
    posterior fails, gets NaN moments, ``p_capture`` NaN, ``needs_touch_check`` True and a
    status saying why; ``method: none`` gives NaN/None columns and status ``"none"``.

    Parameters
    ----------
    estimate : PoseEstimate
    measurement : pepperjax.io.Measurement, optional
        Gives the platform transform (angle test).
    settings : PosteriorSettings or mapping
        A mapping is read by :meth:`PosteriorSettings.from_config`.
    platform : Transform or callable, optional
        Overrides the measurement's M -> P map.
    model : TruncatedCone, optional
        The fitted model (default: the thesis's).
    """
    if not isinstance(estimate, PoseEstimate):
        raise InputError("estimate", type(estimate).__name__, "must be a PoseEstimate")
    s = (
        settings
        if isinstance(settings, PosteriorSettings)
        else PosteriorSettings.from_config(settings)
    )
    if platform is None and measurement is not None:
        platform = platform_of(measurement)
    nan_cols: dict[str, Any] = {c: float("nan") for c in COV_COLUMNS}
    nan_cols.update(
        cp_cov_frame=None,
        cp_std_x=float("nan"),
        cp_std_y=float("nan"),
        cp_std_z=float("nan"),
        p_capture=float("nan"),
    )
    if s.method is None:
        return {**nan_cols, "needs_touch_check": None, "posterior_status": "none"}
    if not estimate.fitted:
        return {**nan_cols, "needs_touch_check": True, "posterior_status": "not_fitted"}
    if estimate.points is None or np.asarray(estimate.points).shape[0] < 10:
        return {**nan_cols, "needs_touch_check": True, "posterior_status": "no_points"}
    try:
        post = posterior_of(estimate, s, platform=platform, model=model)
    except (InputError, np.linalg.LinAlgError, FloatingPointError) as err:
        return {**nan_cols, "needs_touch_check": True, "posterior_status": f"failed: {err}"}
    frame = "P" if post.cov_platform is not None else "M"
    cov = post.cov_platform if frame == "P" else post.cov
    cols = {name: float(cov[i, j]) for name, (i, j) in zip(COV_COLUMNS, _IJ, strict=True)}
    std = np.sqrt(np.diag(cov))
    cols.update(
        cp_cov_frame=frame,
        cp_std_x=float(std[0]),
        cp_std_y=float(std[1]),
        cp_std_z=float(std[2]),
        p_capture=float(post.p_capture),
        needs_touch_check=needs_touch_check(
            post, s.threshold_for(estimate.method), s.rule_for(estimate.method)
        ),
        posterior_status=post.diagnostics.status,
    )
    return cols
