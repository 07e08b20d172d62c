"""The command line as a new user meets it: each expected failure ends in one line naming what is
wrong and what to do (exit 2 for usage errors, 1 for failures), no traceback without --debug, the
same line in the run's log; one row per file found; a sweep's failed run named by report; --help
that lists the choices."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from pepperjax_apps import cli

FAST = ["model.grid=20", "progress=false", "evaluation.figures=false"]


def _call(capsys, args):
    code = cli.main(args)
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err and "Traceback" not in cap.out
    lines = [s for s in cap.err.splitlines() if s.strip()]
    return code, lines, cap.out


def _log_text(run_dir):
    logs = list(run_dir.glob("*.log"))
    assert logs, f"no log in {run_dir}"
    return "\n".join(p.read_text() for p in logs)


def test_empty_dataset_says_no_measurements_found(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    run = tmp_path / "run"
    code, err, _ = _call(capsys, ["estimate", f"dataset.path={empty}", f"hydra.run.dir={run}",
                                  *FAST])
    assert code == 1
    assert len(err) == 1 and f"no measurements found in {empty}" in err[0]
    assert err[0] in _log_text(run)
    assert (run / "estimate.log").exists()  # named for the command, not cli.log
    assert not (run / "results.parquet").exists()
    assert "no measurements found" in json.loads((run / "failed.json").read_text())["error"]


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("dataset.path={missing}", "no such folder"),
        ("cpd.method=foo", "cpd.method"),
        ("model.grid=-5", "model.grid"),
    ],
)
def test_usage_errors_are_one_line_and_exit_2(tiny_angle_test, tmp_path, capsys, override,
                                              needle):
    run = tmp_path / "run"
    override = override.format(missing=tmp_path / "nope")
    args = ["estimate", f"dataset.path={tiny_angle_test}", f"hydra.run.dir={run}", *FAST,
            override]  # last: it wins over FAST's model.grid
    code, err, _ = _call(capsys, args)
    assert code == 2
    assert len(err) == 1 and needle in err[0] and "--help" in err[0]
    if run.exists():  # the error happened inside the run: it is in the run's log too
        assert err[0] in _log_text(run)


def test_debug_shows_the_traceback(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    code = cli.main(["estimate", f"dataset.path={empty}", f"hydra.run.dir={tmp_path / 'r'}",
                     "--debug", *FAST])
    assert code == 1
    assert "Traceback" in capsys.readouterr().err


def test_console_script_exit_status_and_stderr(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "pepperjax_apps.cli", "estimate",
         f"dataset.path={tmp_path / 'missing'}", f"hydra.run.dir={tmp_path / 'r'}", *FAST],
        capture_output=True, text=True, timeout=300,
    )
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    assert "dataset.path=" in out.stderr and "no such folder" in out.stderr


def test_every_file_found_gets_a_row(tiny_angle_test, tmp_path, capsys):
    ds = tmp_path / "ds"
    ds.mkdir()
    files = sorted(tiny_angle_test.glob("*.mcap"))
    for f in files[:2]:
        shutil.copy(f, ds / f.name)
    data = files[2].read_bytes()
    (ds / "cut.mcap").write_bytes(data[: len(data) // 2])  # a copy interrupted half way
    (ds / "noise.mcap").write_bytes(np.random.default_rng(0).bytes(5000))
    run = tmp_path / "run"
    with pytest.warns(UserWarning):  # the reader's DataWarning on the cut file
        code, _, _ = _call(capsys, ["estimate", f"dataset.path={ds}", "cpd.method=rigid",
                                      f"hydra.run.dir={run}", *FAST])
    assert code == 0
    rows = pd.read_parquet(run / "results.parquet").set_index("measurement_id")
    assert len(rows) == 4
    assert rows.loc["noise", "status"] == "unreadable"
    assert rows.loc["noise", "reason"]
    cut = [i for i in rows.index if i not in ("noise", *[f.stem for f in files[:2]])]
    assert len(cut) == 1
    assert rows.loc[cut[0], "reason"].startswith("cut short after ")
    assert "of 51 slices" in rows.loc[cut[0], "reason"]
    m = json.loads((run / "metrics.json").read_text())["metrics"]["rigid"]
    assert (m["n_found"], m["n_skipped"]) == (4, 1)
    assert m["n_fitted"] + m["n_failed"] + m["n_skipped"] == 4
    log = _log_text(run)
    assert "unreadable noise" in log and "Traceback" in log  # the full trace: log only


def test_sweep_with_a_failed_run_is_named_by_report(tiny_angle_test, tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    sweep = tmp_path / "sweep"
    code, err, _ = _call(capsys, ["sweep", f"dataset.path={tiny_angle_test},{empty}",
                                  "dataset.limit=1", "cpd.method=rigid",
                                  f"hydra.sweep.dir={sweep}", *FAST])
    assert code == 1
    assert "1 run(s) of the sweep failed" in err[0] and "no measurements found" in err[1]
    code, err, out = _call(capsys, ["report", str(sweep)])
    assert code == 0
    assert "1 failed run(s):" in out and "no measurements found" in out
    rep = pd.read_csv(sweep / "report.csv")
    assert len(rep) == 2 and rep["failed"].notna().sum() == 1
    code, err, _ = _call(capsys, ["report", str(sweep), "--metric", "bogus"])
    assert code == 2 and len(err) == 1 and "--metric='bogus'" in err[0]


@pytest.mark.parametrize(
    ("args", "code", "needle"),
    [
        (["report", "{tmp}/nope"], 2, "no such directory"),
        (["report", "{tmp}"], 1, "no metrics.json"),
        (["simulate"], 2, "angle_test, greenhouse"),
        (["simulate", "foo"], 2, "unknown scenario 'foo'"),
    ],
)
def test_other_usage_errors(tmp_path, capsys, args, code, needle):
    got, err, _ = _call(capsys, [a.format(tmp=tmp_path) for a in args])
    assert got == code
    assert len(err) == 1 and needle in err[0]


@pytest.mark.parametrize("name", sorted(cli.COMMANDS))
def test_help_of_every_command(name, capsys):
    code = cli.main([name, "--help"])
    cap = capsys.readouterr()
    assert code == 0
    text = cap.out
    assert f"pepperjax {name}" in text.splitlines()[0] and "cli" not in text.splitlines()[0]
    assert "example: pepperjax" in text or "usage:" in text  # report: argparse's own help
    cmd = cli.COMMANDS[name]
    if cmd.word_group:
        from pepperjax.config.usage import choices

        words = choices(cli.config_dir(), cmd.word_group)
        assert words and all(w in text for w in words)


@pytest.mark.parametrize("name", ["tables", "greenhouse", "sweep"])
def test_help_lists_the_groups_a_config_inherits(name, capsys):
    """``tables``/``greenhouse``/``sweep`` extend ``estimate``: their help lists its groups (with
    their own choices winning) and not a group override as a setting."""
    assert cli.main([name, "--help"]) == 0
    text = capsys.readouterr().out
    for group in ("dataset", "model", "cpd", "rig", "posterior"):
        assert f"\n  {group} " in text
    settings = next(line for line in text.splitlines() if line.startswith("settings:"))
    assert "cpd" not in settings and "seed" in settings
    if name == "greenhouse":
        assert "dataset      default greenhouse" in text
