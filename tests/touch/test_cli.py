"""``pepperjax piezo sweep|stability|detect`` through the CLI dispatcher, small overrides."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from pepperjax import ConfigError
from pepperjax_apps.cli import main


def _run(tmp_path, name, *overrides):
    out = tmp_path / name
    assert main(["piezo", name, f"hydra.run.dir={out}", *overrides]) == 0
    return out, json.loads((out / "summary.json").read_text())


def test_detect_from_sim_and_from_its_log(tmp_path):
    small = ["piezo_task.n_stems=4", "piezo_task.n_leaves=2", "piezo_task.movement_minutes=0.2"]
    out, s = _run(tmp_path, "detect", *small, "write_log=true")
    for f in (
        "roc.csv",
        "detect_summary.csv",
        "stem_drops.csv",
        "fig_roc.png",
        "fig_4_31_traces.png",
        "packets.mcap",
    ):
        assert (out / f).is_file(), f
    at = s["at_thresholds"]
    assert set(at) == {"5.0%", "6.5%", "8.0%"}
    assert at["6.5%"]["detection_rate"] >= 3 / 4
    assert at["6.5%"]["median_latency_packets"] == 3
    roc = pd.read_csv(out / "roc.csv")
    fa = roc["false_alarms_per_hour"].to_numpy()
    assert fa[0] > fa[-1] == 0  # 1 % is in the noise, 30 % never fires by chance
    # the logged packets through the MCAP reader: the same code path, the same ROC
    out2 = tmp_path / "from_log"
    log = out / "packets.mcap"
    assert main(["piezo", "detect", f"hydra.run.dir={out2}", "source=mcap", f"log_path={log}"]) == 0
    s2 = json.loads((out2 / "summary.json").read_text())
    assert s2["source"] == "mcap" and s2["n_packets"] == s["n_packets"]
    pd.testing.assert_frame_equal(roc, pd.read_csv(out2 / "roc.csv"))


def test_sweep_and_stability(tmp_path):
    out, s = _run(
        tmp_path,
        "sweep",
        "piezo_task.step_hz=500",
        "piezo_task.n_repeats=2",
        "piezo_task.fit=false",
        "level=energies",
    )
    assert (out / "fig_4_23_sweep.png").is_file() and (out / "sweep.csv").is_file()
    assert s["chosen_drive_hz"] == pytest.approx(71e3, abs=500)
    out, s = _run(
        tmp_path, "stability", "piezo_task.n_runs=2", "piezo_task.n_packets=300", "level=energies"
    )
    assert (out / "fig_4_24_stability.png").is_file()
    assert s["chosen_drive_hz"] == 71e3
    assert s["cv"]["49400.0"] > 3 * s["cv"]["71000.0"]


def test_mistyped_value_names_the_key(tmp_path, capsys):

    from pepperjax.config import piezo_spec

    sensor = {"noise_binz": 1}
    with pytest.raises(ConfigError, match=r"sensor\.noise_binz"):
        piezo_spec(sensor)
    # a mistyped value through the CLI: refused by the typed schema, exit status 2 (usage)
    assert main(["piezo", "detect", f"hydra.run.dir={tmp_path}", "piezo_task.n_stems=many"]) == 2
    err = capsys.readouterr().err
    assert "piezo_task.n_stems=many" in err and "Integer" in err
