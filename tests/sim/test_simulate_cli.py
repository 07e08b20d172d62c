"""``pepperjax simulate``: a tiny angle test end to end through the CLI, and bad values."""

from __future__ import annotations

import re

import numpy as np
import pytest
from omegaconf import OmegaConf

from pepperjax import ConfigError, io
from pepperjax_apps.cli import main


def test_tiny_angle_test_through_the_cli(tmp_path):
    out = tmp_path / "at"
    rc = main([
        "simulate", "angle_test", f"out_dir={out}", "seed=2", "n_fruits=1",
        "angles_deg=[-30,30]", "n_jobs=1", "progress=false", "scenario.camera_scale=0.125",
        f"hydra.run.dir={tmp_path / 'hydra'}",
    ])  # fmt: skip
    assert rc == 0
    ds = io.open_dataset(out)
    assert len(ds) == 4
    pairs = set()
    for m in ds:
        pairs.add((m.metadata["alpha_deg"], m.metadata["beta_deg"]))
        assert m.truth is not None and m.truth.cutting_point_platform_mm is not None
        assert m.ranges_mm.shape == (51, 682) and np.isnan(m.ranges_mm).any()
        assert m.image.shape == (90, 160, 3)
        assert m.metadata["scenario"] == "angle_test" and m.metadata["seed"] == 2
    assert pairs == {(-30.0, -30.0), (-30.0, 30.0), (30.0, -30.0), (30.0, 30.0)}
    assert (out / "simulate.json").is_file()


def test_mistyped_values_name_the_key(tmp_path, capsys):
    from pepperjax.config import simulate_settings

    base = {"out_dir": str(tmp_path), "seed": 0, "n_fruits": 1, "angles_deg": [0],
            "scenario": {"name": "angle_test", "camera_scale": 0.125}}  # fmt: skip
    for key, value, match in [
        ("n_fruits", -1, "n_fruits=-1"),
        ("seed", "abc", "seed='abc'"),
        ("angles_deg", ["x"], "angles_deg"),
        ("n_jobs", 1.5, "n_jobs"),
    ]:
        cfg = OmegaConf.create({**base, key: value})
        with pytest.raises(ConfigError, match=re.escape(match)):
            simulate_settings(OmegaConf.to_container(cfg))
    cfg = OmegaConf.create({**base, "scenario": {"name": "angle_test", "lidar": "SICK"}})
    with pytest.raises(ConfigError, match=r"scenario\.lidar"):
        simulate_settings(OmegaConf.to_container(cfg))
    code = main(["simulate", "angle_test", f"out_dir={tmp_path}", "seed=abc",
                 f"hydra.run.dir={tmp_path / 'h'}"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "seed=abc" in err and "Integer" in err  # refused by the typed schema
