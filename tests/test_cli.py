"""The command line end to end: estimate, tables, a 2 x 2 sweep + report, SLURM (local), errors."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from pepperjax.evaluation import thesis_table
from pepperjax_apps import cli

pytestmark = pytest.mark.slow  # end-to-end runs of the apps

FAST = ["model.grid=20", "progress=false", "evaluation.figures=false"]


def _run(args):
    assert cli.main(args) == 0


def test_estimate_writes_results(tiny_angle_test, tmp_path):
    out = tmp_path / "est"
    _run(
        [
            "estimate",
            f"dataset.path={tiny_angle_test}",
            "dataset.limit=2",
            "cpd.method=both",
            f"hydra.run.dir={out}",
            *FAST,
        ]
    )
    rows = pd.read_parquet(out / "results.parquet")
    assert len(rows) == 4 and set(rows["method"]) == {"affine", "rigid"}
    for col in (
        "measurement_id",
        "method",
        "fruit_id",
        "alpha_deg",
        "beta_deg",
        "status",
        "ex_mm",
        "ey_mm",
        "ez_mm",
        "total_mm",
        "cp_x",
        "cp_y",
        "cp_z",
        "true_x",
        "true_y",
        "true_z",
        "t_cpd_s",
    ):
        assert col in rows.columns, col
    assert (rows["status"] == "ok").all()
    assert (rows["total_mm"] < 15).all()
    metrics = json.loads((out / "metrics.json").read_text())["metrics"]
    assert metrics["rigid"]["n"] == 2


def test_tables_writes_thesis_shaped_tables(tiny_angle_test, tmp_path):
    out = tmp_path / "tab"
    _run(["tables", f"dataset.path={tiny_angle_test}", f"hydra.run.dir={out}", *FAST])
    t32 = pd.read_csv(out / "table_3_2.csv")
    assert set(thesis_table("3-2").columns) <= set(t32.columns)
    assert len(t32) == 4  # 2 x 2 positions
    t33 = pd.read_csv(out / "table_3_3.csv")
    assert list(t33.columns) == list(thesis_table("3-3").columns)
    assert "Table 3-3" in (out / "tables.md").read_text()


def test_sweep_2x2_and_report(tiny_angle_test, tmp_path):
    sweep_dir = tmp_path / "sweep"
    _run(
        [
            "sweep",
            f"dataset.path={tiny_angle_test}",
            "dataset.limit=1",
            "cpd.method=rigid,affine",
            "cloud.dbscan.eps=8,12",
            f"hydra.sweep.dir={sweep_dir}",
            *FAST,
        ]
    )
    runs = sorted(p.parent.name for p in sweep_dir.rglob("metrics.json"))
    assert len(runs) == 4
    _run(["report", str(sweep_dir), "--metric", "mean_total_mm"])
    rep = pd.read_csv(sweep_dir / "report.csv")
    assert len(rep) == 4
    assert {"cpd.method", "cloud.dbscan.eps", "mean_total_mm"} <= set(rep.columns)
    assert rep["mean_total_mm"].is_monotonic_increasing
    assert (sweep_dir / "report.md").exists() and (sweep_dir / "report.parquet").exists()


def test_slurm_launcher_in_local_mode(tiny_angle_test, tmp_path):
    sweep_dir = tmp_path / "slurm"
    _run(
        [
            "sweep",
            "hydra/launcher=slurm_local",
            f"dataset.path={tiny_angle_test}",
            "dataset.limit=1",
            "cpd.method=rigid",
            f"hydra.sweep.dir={sweep_dir}",
            *FAST,
        ]
    )
    (metrics,) = list(sweep_dir.rglob("metrics.json"))
    assert json.loads(metrics.read_text())["metrics"]["rigid"]["n"] == 1


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("cloud.dbscan.epss=3", "cloud.dbscan.epss"),
        ("cloud.dbscan.eps=abc", "cloud.dbscan.eps"),
        ("cpd.method=nonrigid", "cpd.method"),
        ("model.grid=2", "model.grid"),
    ],
)
def test_bad_override_names_the_key(tiny_angle_test, tmp_path, capsys, override, needle):
    code = cli.main(
        [
            "estimate",
            f"dataset.path={tiny_angle_test}",
            override,
            f"hydra.run.dir={tmp_path}",
            "progress=false",
        ]
    )
    assert code == 2  # a usage error
    cap = capsys.readouterr()
    assert needle in cap.err + cap.out


def test_unknown_command_and_help(capsys):
    assert cli.main(["frobnicate"]) == 2
    assert "unknown command" in capsys.readouterr().err
    assert cli.main(["--help"]) == 0
    assert "simulate" in capsys.readouterr().out


def test_estimate_with_laplace_posterior_columns(tiny_angle_test, tmp_path):
    out = tmp_path / "post"
    _run(
        [
            "estimate",
            f"dataset.path={tiny_angle_test}",
            "dataset.limit=1",
            "cpd.method=rigid",
            "posterior=laplace",
            "posterior.touch_rule={}",  # the P(capture) rule, one threshold (checked below)
            "posterior.threshold_by_method={}",
            f"hydra.run.dir={out}",
            *FAST,
        ]
    )
    rows = pd.read_parquet(out / "results.parquet")
    cols = [
        "cp_cov_xx",
        "cp_cov_xy",
        "cp_cov_xz",
        "cp_cov_yy",
        "cp_cov_yz",
        "cp_cov_zz",
        "p_capture",
        "needs_touch_check",
    ]
    assert set(cols) <= set(rows.columns)
    r = rows.iloc[0]
    assert r["cp_cov_xx"] > 0 and r["cp_cov_yy"] > 0 and r["cp_cov_zz"] > 0
    assert 0.0 <= r["p_capture"] <= 1.0
    # the decision also asks for a check whenever the posterior's diagnostics are not ok
    expect = bool(r["p_capture"] < 0.9 or r["posterior_status"] != "ok")
    assert bool(r["needs_touch_check"]) == expect


def test_greenhouse_scores(tmp_path):
    from pepperjax.sim import scenes

    data = tmp_path / "gh"
    scenes.greenhouse(data, seed=2, n_fruits=2, camera_scale=0.25, type_weights=(1, 1, 0, 0),
                      n_jobs=1, progress=False)  # fmt: skip
    out = tmp_path / "ghout"
    _run(["greenhouse", f"dataset.path={data}", f"hydra.run.dir={out}", "model.grid=20",
          "progress=false"])  # fmt: skip
    scores = pd.read_csv(out / "greenhouse_scores.csv")
    assert set(scores["method"]) == {"affine", "rigid"}
    allrows = scores[scores["occlusion"] == "all"]
    assert ((allrows["mean_score_3d"] >= 0) & (allrows["mean_score_3d"] <= 1)).all()
    assert "mean_score_image" in scores.columns
    fails = pd.read_csv(out / "dbscan_failures.csv")
    assert {"fruit_split", "fruits_merged"} <= set(fails.columns)
    assert list(out.glob("fig_3_17_*.png"))
