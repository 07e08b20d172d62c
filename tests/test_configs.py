"""Every config composes and builds its library objects: each primary config of configs/, each
option of each config group (in a primary that uses the group), the typed schema's checks, and
the half-ellipsoid model run end to end through ``model=half_ellipsoid``."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

from pepperjax import ConfigError
from pepperjax.config import methods_of, pipeline_config, simulate_settings, to_plain
from pepperjax.models import HalfEllipsoid, TruncatedCone
from pepperjax_apps.cli import COMMANDS, config_dir

ROOT = config_dir()
PRIMARIES = sorted(p.stem for p in ROOT.glob("*.yaml"))
GROUPS = sorted(
    {str(p.parent.relative_to(ROOT)) for p in ROOT.rglob("*.yaml") if p.parent != ROOT}
)


def _compose(name: str, overrides=()):
    hydra_group = any(o.startswith("hydra/") for o in overrides)
    with initialize_config_dir(config_dir=str(ROOT), version_base="1.3"):
        cfg = compose(name, overrides=list(overrides), return_hydra_config=hydra_group)
    if hydra_group:  # hydra's own node resolves only inside a run
        assert cfg.hydra.launcher._target_
        return cfg
    for key in OmegaConf.missing_keys(cfg):  # mandatory values (out_dir: ???) get a stand-in
        OmegaConf.update(cfg, key, "x", force_add=True)
    return cfg


def _build(name: str, cfg) -> list:
    """The library objects a composed config turns into (what its app would build)."""
    built = []
    # what the apps hand to pepperjax.config (hydra's own node resolves only inside a run)
    cfg = to_plain(OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"]))
    if "model" in cfg and "cloud" in cfg and "vision" in cfg:
        for method in methods_of(cfg) if "cpd" in cfg else [None]:
            built.append(pipeline_config(cfg, method))
    if name == "simulate":
        built.append(simulate_settings(cfg))
    post = cfg.get("posterior")
    if post is not None:
        from pepperjax.config import posterior_settings

        built.append(posterior_settings(post))
    return built


def _primary_with(group: str) -> str:
    top = group.split("/")[0]
    for name in PRIMARIES:
        if top == "hydra":
            return name
        text = (ROOT / f"{name}.yaml").read_text()  # a group of its defaults, not a plain key
        if top in _compose(name) and (f"- {top}:" in text or f"override {top}:" in text):
            return name
    raise AssertionError(f"no primary config uses the group {group!r}")


@pytest.mark.parametrize("name", PRIMARIES)
def test_every_primary_config_composes_and_builds(name):
    cfg = _compose(name)
    built = _build(name, cfg)
    OmegaConf.to_container(cfg, resolve=True)  # every interpolation resolves
    if name in ("estimate", "tables", "greenhouse", "sweep"):
        assert built and isinstance(built[0].model, TruncatedCone)


@pytest.mark.parametrize("group", GROUPS)
def test_every_group_option_composes_and_builds(group):
    name = _primary_with(group)
    options = sorted(p.stem for p in (ROOT / group).glob("*.yaml"))
    assert options
    for option in options:
        cfg = _compose(name, [f"{group}={option}"])
        _build(name, cfg)


def test_every_hydra_command_has_its_primary_config():
    for cmd in COMMANDS.values():
        if cmd.config_name is not None:
            assert (ROOT / f"{cmd.config_name}.yaml").exists(), cmd.config_name


def test_the_model_group_builds_both_models():
    cone = pipeline_config(to_plain(_compose("estimate", ["model=cone"]))).model
    ell = _compose("estimate", ["model=half_ellipsoid", "model.radius=20"])
    ell = pipeline_config(to_plain(ell)).model
    assert isinstance(cone, TruncatedCone) and isinstance(ell, HalfEllipsoid)
    assert float(ell.radius) == 20.0


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("cloud.dbscan.epss=3", "epss"),  # unknown key: refused by the schema
        ("model.grid=abc", "model.grid"),  # wrong type: refused by the schema
        ("dataset.limit=many", "dataset.limit"),
        ("model.radius=3", "radius"),  # a key of the other model
    ],
)
def test_schema_refuses_bad_overrides(override, needle):
    with pytest.raises(ConfigCompositionException) as exc:
        _compose("estimate", [override])
    assert needle in str(exc.value) + str(exc.value.__cause__)


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("model.grid=2", "model.grid"),
        ("model.r_top=-1", "model.r_top"),
        ("model.r_top=0", "model.r_top"),  # the model's own range check, named as the key
        ("cpd.method=nonrigid", "cpd.method"),
        ("cpd.w=1.5", "cpd.w"),
        ("cloud.segment_mode=box", "cloud.segment_mode"),
        ("vision.s_low=2", "s_low"),
    ],
)
def test_range_checks_name_the_key(override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        pipeline_config(to_plain(_compose("estimate", [override])))


def test_model_switches_may_be_zero():
    """Settings whose 0 means "off" (not dimensions) pass the config and reach the model."""
    over = ["model=superellipsoid", "model.extent_sd_mm=0", "model.cluster_pick_min_points=0"]
    model = pipeline_config(to_plain(_compose("estimate", over))).model
    assert model.cluster_pick is None and model.extent is None
    with pytest.raises(ConfigError, match=r"model\.extent_sd_mm"):
        bad = ["model=superellipsoid", "model.extent_sd_mm=-1"]
        pipeline_config(to_plain(_compose("estimate", bad)))


def test_no_dead_keys():
    cfg = _compose("estimate")
    assert "out_dir" not in cfg and "capture_radius_mm" not in cfg.evaluation
    assert "name" not in cfg.model


@pytest.mark.slow
def test_half_ellipsoid_runs_through_estimate(tiny_angle_test, tmp_path):
    from pepperjax_apps.cli import main

    out = tmp_path / "ell"
    code = main(
        [
            "estimate",
            f"dataset.path={tiny_angle_test}",
            "dataset.limit=1",
            "cpd.method=rigid",
            "model=half_ellipsoid",
            "model.grid=20",
            "progress=false",
            f"hydra.run.dir={out}",
        ]
    )
    assert code in (0, None)
    rows = pd.read_parquet(Path(out) / "results.parquet")
    assert rows["status"].tolist() == ["ok"] and rows["total_mm"].iloc[0] < 30


def test_cpd_strategies_are_target_nodes():
    from pepperjax.cpd import Affine, Rigid

    pcfg = pipeline_config(to_plain(_compose("estimate", ["cpd.method=all"])))
    assert methods_of(to_plain(_compose("estimate", ["cpd.method=all"]))) == ["affine", "rigid"]
    assert isinstance(pcfg.cpd.strategy("affine"), Affine)
    assert isinstance(pcfg.cpd.strategy("rigid"), Rigid)
    for override, needle in [
        ("+cpd.strategies.rigid2._target_=pepperjax.cpd.Rigid", "named 'rigid'"),
        ("cpd.strategies.rigid._target_=pepperjax.models.TruncatedCone", "MStep"),
        ("cpd.strategies.rigid._target_=pepperjax.cpd.NoSuchStep", "cpd.strategies.rigid"),
    ]:
        with pytest.raises(ConfigError, match=needle):
            pipeline_config(to_plain(_compose("estimate", [override])))


def test_a_custom_strategy_runs_through_the_pipeline(tiny_angle_test):
    """An M-step registered under a new name is what the pipeline runs for that name: here a
    renamed rigid M-step gives the rigid fit."""
    from typing import ClassVar

    from pepperjax import io, pipeline
    from pepperjax.cpd import Rigid

    class RenamedRigid(Rigid):
        name: ClassVar[str] = "rigid_renamed"

    m = io.open_dataset(tiny_angle_test).get(io.open_dataset(tiny_angle_test).ids[0])
    base = pipeline_config(to_plain(_compose("estimate", ["model.grid=20"])))
    custom = pipeline.PipelineConfig(
        vision=base.vision, cloud=base.cloud, model=base.model, grid=base.grid,
        cpd=pipeline.CPDParams(method="rigid_renamed", strategies=(RenamedRigid(),)),
    )  # fmt: skip
    ref = pipeline.estimate(m, base, "rigid")
    est = pipeline.estimate(m, custom)
    assert est.method == "rigid_renamed" and est.fitted and ref.fitted
    assert abs(est.cutting_point - ref.cutting_point).max() < 1e-3
    with pytest.raises(Exception, match="rigid_renamed"):
        pipeline.estimate_batch([m], base, ["rigid_renamed"])


def test_posterior_method_as_a_target_node():
    from pepperjax.config import posterior_settings
    from pepperjax.posterior import Emcee, Laplace

    section = to_plain(_compose("estimate", ["posterior=laplace"]))["posterior"]
    by_name = posterior_settings(section)
    assert isinstance(by_name.method, Laplace)
    node = {"_target_": "pepperjax.posterior.Emcee", "n_walkers": 16, "n_steps": 600, "burn": 100}
    built = posterior_settings({**section, "method": node})
    assert isinstance(built.method, Emcee) and built.method.n_walkers == 16
    assert built.discrepancy_for("rigid") == by_name.discrepancy_for("rigid")  # the rest as given
    with pytest.raises(ConfigError, match=r"posterior\.method"):
        posterior_settings({**section, "method": {"_target_": "pepperjax.cpd.Rigid"}})
    with pytest.raises(ConfigError, match=r"posterior\.method\.n_steps"):  # the strategy's check
        posterior_settings({**section, "method": {**node, "n_steps": 50}})
    assert posterior_settings(None) is None


def test_estimator_selects_the_target_at_the_rigs_registration_row():
    # rig=thesis registers targets at the code's row 360 (not cc_y): the estimator shares that
    # nominal setting; an explicit vision.centre_row_px wins; the ideal rig keeps cc_y
    assert pipeline_config(to_plain(_compose("estimate"))).vision.centre_row_px is None
    thesis = pipeline_config(to_plain(_compose("estimate", ["rig=thesis"])))
    assert thesis.vision.centre_row_px == 360.0 and thesis.vision.target == "registered"
    own = ["rig=thesis", "vision.centre_row_px=300", "vision.target=centre_row"]
    v = pipeline_config(to_plain(_compose("estimate", own))).vision
    assert (v.centre_row_px, v.target) == (300.0, "centre_row")
    with pytest.raises(ConfigError, match=r"vision\.target"):
        pipeline_config(to_plain(_compose("estimate", ["vision.target=nearest"])))


def test_registered_centroid_reads_the_acquisitions_record():
    from types import SimpleNamespace

    from pepperjax.pipeline import registered_centroid

    assert registered_centroid(SimpleNamespace(metadata={})) is None
    rig = SimpleNamespace(metadata={"target_centroid_px": [10, 20], "centroid_px": [1, 2]})
    assert registered_centroid(rig).tolist() == [10.0, 20.0]
    assert registered_centroid(SimpleNamespace(metadata={"centroid_px": [1, 2]})).tolist() == [1, 2]
    assert registered_centroid(SimpleNamespace(metadata={"centroid_px": [1]})) is None


def test_cpd_coarse_to_fine_settings_reach_the_pipeline():
    # off by default (exact EM); on from the CLI keys; a bad value is named by its key
    assert not pipeline_config(to_plain(_compose("estimate"))).cpd.coarse_to_fine
    on = ["model.grid=100", "cpd.coarse_stride=4", "cpd.coarse_iter=20"]
    c = pipeline_config(to_plain(_compose("estimate", on))).cpd
    assert (c.coarse_stride, c.coarse_iter, c.coarse_to_fine) == (4, 20, True)
    with pytest.raises(ConfigError, match=r"cpd\.coarse_iter"):
        pipeline_config(to_plain(_compose("estimate", ["cpd.coarse_iter=-1"])))
