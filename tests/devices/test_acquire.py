"""``pepperjax acquire`` on twins: clean stops (unplug, timeout, Ctrl-C), a ``kill -9`` that leaves
a dataset whose complete files estimate, the app's config checks and port detection."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import warnings
from types import SimpleNamespace

import pytest

from pepperjax import ConfigError
from pepperjax.devices import DeviceError, acquire, find_port, twin_rig
from pepperjax.io import DataWarning, open_dataset, read_measurement


def _fail_lidar_after(tw, n: int, action):
    """Run ``action(tw)`` when the rig asks the LIDAR for scan number ``n`` (1-based)."""
    scan = tw.lidar.get_scan
    count = {"n": 0}

    def get_scan(*a, **k):
        count["n"] += 1
        if count["n"] == n:
            action(tw)
        return scan(*a, **k)

    tw.lidar.get_scan = get_scan
    tw.rig.lidar = tw.lidar


def test_unplug_mid_scan_stops_cleanly_and_keeps_what_was_taken(tmp_path):
    rig, tw = twin_rig(1, seed=0)
    _fail_lidar_after(tw, 11, lambda tw: tw.lidar.t.unplug())
    s = acquire(tmp_path, rig=rig, n_targets=1, progress=False, id_prefix="u")
    assert s["status"] == "device_error" and s["targets"][0]["status"] == "disconnected"
    assert s["targets"][0]["n_slices"] == 10 and "disconnected" in s["errors"][0]
    # clean stop: the slider went home, the (gone) LIDAR is reported, every port is closed
    assert tw.slider_emulator.height_at(tw.clock()) == 0.0
    assert any("laser off" in p for p in s["clean_stop_problems"])
    assert tw.slider.t.closed and tw.lidar.t.closed
    ds = open_dataset(tmp_path)
    assert ds.ids == ["u_t0"] and not list(tmp_path.glob(".*.tmp"))
    with pytest.warns(DataWarning):
        m = read_measurement(ds.path("u_t0"))
    assert m.n_slices == 10 and m.metadata["incomplete"] is True
    assert (tmp_path / "acquire.json").is_file()


def test_timeout_and_ctrl_c_stop_cleanly(tmp_path):
    rig, tw = twin_rig(1, seed=1)
    tw.lidar_emulator.inject("drop", skip=4 + 6, count=4)  # slice 7: 1 try + 3 retries time out
    s = acquire(tmp_path / "to", rig=rig, n_targets=1, progress=False, id_prefix="t")
    assert s["status"] == "device_error" and s["targets"][0]["n_slices"] == 6
    assert "failed 4 times" in s["errors"][0] and s["clean_stop_problems"] == []
    assert not tw.lidar_emulator.laser and tw.slider_emulator.height_at(tw.clock()) == 0.0

    rig, tw = twin_rig(1, seed=2)

    def interrupt(tw):
        raise KeyboardInterrupt

    _fail_lidar_after(tw, 5, interrupt)
    s = acquire(tmp_path / "cc", rig=rig, n_targets=1, progress=False, id_prefix="c")
    assert s["status"] == "interrupted" and s["clean_stop_problems"] == []
    assert not tw.lidar_emulator.laser and tw.slider_emulator.height_at(tw.clock()) == 0.0
    assert not list((tmp_path / "cc").glob("*.mcap")) and not list((tmp_path / "cc").glob(".*"))
    assert len(open_dataset(tmp_path / "cc")) == 0


@pytest.mark.slow
def test_kill_9_leaves_a_dataset_whose_complete_files_estimate(tmp_path):
    out = tmp_path / "D"
    cmd = [sys.executable, "-m", "pepperjax_apps.cli", "acquire", "devices=twin", f"out_dir={out}",
           "n_targets=3", "progress=false", f"hydra.run.dir={tmp_path / 'h'}"]  # fmt: skip
    err = tmp_path / "stderr.txt"
    with open(err, "wb") as f:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=f,
                                env={**os.environ, "JAX_PLATFORMS": "cpu"})  # fmt: skip
    manifest = out / "manifest.jsonl"
    deadline = time.time() + 240
    while time.time() < deadline and proc.poll() is None:
        if manifest.exists() and manifest.read_text().count("\n") >= 1:
            break
        time.sleep(0.2)
    assert proc.poll() is None, err.read_text()[-2000:]
    os.kill(proc.pid, signal.SIGKILL)  # mid-run: the second target is being scanned
    proc.wait(timeout=30)
    ds = open_dataset(out)
    assert 1 <= len(ds) < 3 and not (out / "acquire.json").exists()
    with warnings.catch_warnings():
        warnings.simplefilter("error", DataWarning)  # every listed file is complete
        ms = list(ds)
    assert all(m.n_slices == 51 and m.metadata["rig"] == "prototype2" for m in ms)

    from pepperjax_apps.cli import main

    # the small grid of the other end-to-end tests (tests/test_cli.py): their compiled programs
    assert main(["estimate", f"dataset.path={out}", "progress=false", "model.grid=20",
                 f"hydra.run.dir={tmp_path / 'e'}"]) == 0  # fmt: skip
    import pandas as pd

    rows = pd.read_csv(tmp_path / "e" / "results.csv")
    assert len(rows) == 2 * len(ms) and set(rows["status"]) == {"ok"}


def test_app_settings_name_the_bad_key(tmp_path):
    from pepperjax.config import acquire_settings as settings

    cfl = {"R": [[0, -1, 0], [0, 0, -1], [1, 0, 0]], "t": [0, 65, 5]}
    base = {"out_dir": str(tmp_path), "devices": {"kind": "twin"}, "n_targets": 2,
            "nominal": {"camera_scale": 0.1, "camera_from_lidar": cfl}, "protocol": {}}  # fmt: skip
    kw = settings(base)
    assert kw["devices"] == "twin" and kw["n_targets"] == 2
    assert kw["config"].protocol.slice_step_mm == 2.0
    for key, patch in [
        ("n_targets", {"n_targets": 0}),
        ("devices.kind", {"devices": {"kind": "robot"}}),
        ("nominal.camera_from_lidar.t", {"nominal": {"camera_from_lidar": {**cfl, "t": [0, 1]}}}),
        ("protocol.slice_step_mm", {"protocol": {"slice_step_mm": -2}}),
        ("out_dir", {"out_dir": "???"}),
    ]:  # fmt: skip
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            settings({**base, **patch})


def test_find_port_by_usb_id():
    P = SimpleNamespace
    ports = [P(device="/dev/ttyACM0", vid=0x15D1, pid=0x0000), P(device="/dev/ttyACM1",
             vid=0x2341, pid=0x0043), P(device="/dev/ttyS0", vid=None, pid=None)]  # fmt: skip
    assert find_port("lidar", ports=ports) == "/dev/ttyACM0"
    assert find_port("slider", ports=ports) == "/dev/ttyACM1"
    with pytest.raises(DeviceError, match="no port"):
        find_port("piezo", ports=ports)
    two = [*ports, P(device="/dev/ttyACM2", vid=0x2341, pid=0x0043)]
    with pytest.raises(DeviceError, match="2 ports"):
        find_port("slider", ports=two)
    assert find_port("slider", ports=two, exclude=("/dev/ttyACM1",)) == "/dev/ttyACM2"
