"""Prototype I: SVD/ICP fit, Table 3-1 data, the lab twin and the pipeline (fast)."""

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from pepperjax import geometry, io
from pepperjax import prototype1 as p1
from pepperjax import prototype1_study as study
from pepperjax._errors import InputError
from pepperjax.sim import prototype1 as s1

CFG = p1.Prototype1Config()


def _random_pose(rng, max_deg=180.0):
    R = Rotation.from_rotvec(rng.normal(size=3) * np.radians(max_deg) / np.sqrt(3)).as_matrix()
    return R, rng.uniform(-300, 300, 3)


def _angle_deg(Ra, Rb):
    return np.degrees(Rotation.from_matrix(np.asarray(Ra) @ np.asarray(Rb).T).magnitude())


def test_svd_fit_with_correspondences_is_exact():
    rng = np.random.default_rng(1)
    A = p1.model_samples(CFG)
    R, t = _random_pose(rng)
    B = A @ R.T + t
    Rf, tf = geometry.kabsch(A, B)  # eq. 3-4..3-11 with known pairs
    assert _angle_deg(Rf, R) < 1e-3
    np.testing.assert_allclose(np.asarray(tf), t, atol=1e-3)
    # ICP started at the answer keeps it (every pair is its own closest point)
    fit = p1.icp(A, B, geometry.Transform.similarity(R, 1.0, t))
    assert fit.rms_mm < 1e-3 and _angle_deg(fit.transform.R, R) < 1e-3


def _elliptic_scene():
    """Model samples ``A`` of an elliptic half-cylinder with ends (no continuous symmetry, so all
    of R is observable) and a target ``B``: a random subset of a finer sampling of the surface at
    pose ``(R, t)`` with 0.5 mm noise."""
    rng = np.random.default_rng(2)
    squash = np.array([1.0, 0.6, 1.0])
    A = p1.model_samples(CFG) * squash
    R = np.asarray(geometry.matrix_from_euler(0.3, -0.2, 0.1), float)
    t = np.array([350.0, -20.0, 90.0])
    fine = p1.model_samples(p1.Prototype1Config(n_angle=157, n_height=211)) * squash
    sub = fine[rng.choice(len(fine), 1500, replace=False)]
    return A, sub @ R.T + t + rng.normal(scale=0.5, size=sub.shape), R, t


def test_icp_without_correspondences_reaches_the_noise_level():
    A, B, R, t = _elliptic_scene()
    dR = Rotation.from_rotvec([0.08, -0.05, 0.04]).as_matrix()
    start = geometry.Transform.similarity(dR @ R, 1.0, t + np.array([8.0, -6.0, 5.0]))
    fit = p1.icp(A, B, start)
    assert fit.converged
    assert _angle_deg(fit.transform.R, R) < 0.5
    np.testing.assert_allclose(np.asarray(fit.transform.t), t, atol=1.0)
    assert fit.rms_mm < 1.5  # noise 0.5 mm plus the model's sample spacing
    # CPD rigid lands on the same pose
    cpd = p1.fit_cpd(A, B)
    assert _angle_deg(cpd.transform.R, R) < 1.0


def test_cpd_with_the_scale_held_at_one():
    A, B, R, _ = _elliptic_scene()
    fit = p1.fit_cpd(A, B, scale=False)
    M = np.asarray(fit.transform.A, float)
    np.testing.assert_allclose(M.T @ M, np.eye(3), atol=1e-5)  # a rotation: scale exactly 1
    assert _angle_deg(M, R) < 1.0


def test_icp_on_the_cylinder_recovers_the_axis():
    # a cylinder's spin about its axis is free; its axis (roll and pitch) is not
    rng = np.random.default_rng(6)
    R = np.asarray(geometry.matrix_from_euler(np.radians(20.0), np.radians(-25.0), 0.0), float)
    fine = p1.model_samples(p1.Prototype1Config(n_angle=97, n_height=131))
    sub = fine[rng.choice(len(fine), 1500, replace=False)]
    B = sub @ R.T + [350.0, 0.0, 90.0] + rng.normal(scale=1.0, size=sub.shape)
    fit = p1.icp(p1.model_samples(CFG), B)  # default start: principal axis
    got = p1.axis_roll_pitch(np.asarray(fit.transform.R)[:, 2])
    np.testing.assert_allclose(got, [20.0, -25.0], atol=0.5)


def test_icp_rejects_bad_input():
    with pytest.raises(InputError, match="target"):
        p1.icp(p1.model_samples(CFG), np.full((5, 3), np.nan))


def test_axis_angles_match_eq_3_13_3_14_and_table_convention():
    for roll, pitch in [(0.0, 0.0), (15.0, -30.0), (-25.0, 20.0)]:
        R = geometry.matrix_from_euler(np.radians(roll), np.radians(pitch), 0.0)
        got = p1.axis_roll_pitch(np.asarray(R)[:, 2])
        want = np.degrees(np.asarray(geometry.euler_from_matrix(R)[:2]))
        np.testing.assert_allclose(got, want, atol=1e-4)
    # §3.2.3: fruit 1's printed R_1 "88.68° and 84.44° for roll and pitch"
    R1 = np.array([[0.9953, 0.0001, 0.0968], [0.0022, 0.9997, -0.0229], [-0.0968, 0.0230, 0.9950]])
    roll, pitch, _ = geometry.euler_from_matrix(R1)
    tr, tp = p1.table_angles(np.degrees(roll), np.degrees(pitch))
    np.testing.assert_allclose([tr, tp], [88.68, 84.44], atol=0.02)


def test_table_3_1_columns_and_set_angles():
    t = p1.thesis_table_3_1()
    assert tuple(t.columns) == p1.TABLE_3_1_COLUMNS
    assert len(t) == 9
    grid = {(r, p) for r in (60, 75, 90) for p in (60, 75, 90)}
    assert set(zip(t.set_roll_deg, t.set_pitch_deg, strict=True)) == grid
    # error = set - calculated, except the misprinted calculated pitch of (90, 60)
    ok = ~((t.set_roll_deg == 90) & (t.set_pitch_deg == 60))
    np.testing.assert_allclose(t.set_roll_deg - t.calc_roll_deg, t.err_roll_deg, atol=0.011)
    np.testing.assert_allclose(
        (t.set_pitch_deg - t.calc_pitch_deg)[ok], t.err_pitch_deg[ok], atol=0.011
    )
    assert t.err_roll_deg.abs().max() == pytest.approx(6.25)  # §3.2.3's highest error


@pytest.mark.parametrize(("roll", "pitch"), [(75.0, 60.0), (60.0, 90.0)])
def test_lab_cylinder_at_set_angles_ideal_rig(roll, pitch):
    rng = np.random.default_rng(3)
    exact = s1.lab_measurement(roll, pitch, rng=rng, noise=False)
    assert exact.n_beams == 68_200  # 100 slices x 682 beams (§3.2.4)
    res = p1.estimate(exact.points, exact.segment, exact.camera_M)
    assert res.status == "ok"
    got = p1.table_angles(res.roll_deg, res.pitch_deg)
    np.testing.assert_allclose(got, [roll, pitch], atol=0.3)  # mm rounding, model sampling
    # with the UG01 datasheet noise (sigma 10 mm per beam) the error stays within ~1.5 deg
    noisy = s1.lab_measurement(roll, pitch, rng=rng)
    res = p1.estimate(noisy.points, noisy.segment, noisy.camera_M)
    got = p1.table_angles(res.roll_deg, res.pitch_deg)
    np.testing.assert_allclose(got, [roll, pitch], atol=2.0)


def test_cluster_choice_and_failures():
    rng = np.random.default_rng(4)
    m = s1.lab_measurement(90.0, 90.0, rng=rng, noise=False)
    labels = p1.dbscan_labels(m.points)
    lab, n = p1.cluster_in_segment(m.points, labels, m.segment, m.camera_M, fc=CFG.fc)
    chosen = m.points[labels == lab]
    # the chosen cluster is the cylinder: every point within 1 mm of its surface
    c = np.asarray(s1.LabCylinder().centre_mm)
    radial = np.hypot(chosen[:, 0] - c[0], chosen[:, 1] - c[1])
    assert n > 500 and np.all(np.abs(radial - 30.0) < 1.5)
    empty = p1.estimate(np.zeros((0, 3)), m.segment, m.camera_M)
    assert empty.status == "no_points" and np.isnan(empty.roll_deg)
    blank = p1.estimate(m.points, np.zeros_like(m.segment), m.camera_M)
    assert blank.status == "no_target"


def test_crop_keeps_the_target():
    m = s1.lab_measurement(90.0, 90.0, rng=np.random.default_rng(5), noise=False)
    small = p1.crop(m.points)
    assert 0 < len(small) < len(m.points) / 10
    assert np.all((small[:, 0] > 100) & (small[:, 0] < 500))


def test_table_summaries_on_the_thesis_table():
    t = p1.thesis_table_3_1()
    mae = p1.mean_abs_error_per_angle(t)
    assert list(mae.columns) == [90, 75, 60]
    assert mae.loc["roll", 75] == pytest.approx((4.36 + 3.12 + 6.25) / 3)
    pd_t = p1.table_3_1(t)  # one row per setting already: the mean is the table itself
    np.testing.assert_allclose(pd_t.to_numpy(), t.to_numpy())
    two = pd.concat([t, t], ignore_index=True)  # two identical repeats
    lo, hi = p1.mae_sampling_range(two, n_draws=50)
    np.testing.assert_allclose(lo.to_numpy(), mae.to_numpy())
    np.testing.assert_allclose(hi.to_numpy(), mae.to_numpy())


def test_lab_report_judges_table_by_table():
    t = p1.thesis_table_3_1()
    two = pd.concat([t.assign(repeat=0), t.assign(repeat=1)], ignore_index=True)
    off = two.copy()
    off.loc[off.repeat == 1, "err_roll_deg"] += 3.0  # table 1 misses every roll cell
    md, summ = study.lab_report({"same": two, "off": off}, 2.0)
    assert summ["same"]["n_tables_within"] == 2 and summ["same"]["cells_inside_90"] == 6
    assert summ["off"]["per_table_within"] == [True, False]
    assert "| thesis | roll | 1.75 | 4.58 | 2.65 |" in md
    assert "1 of 2 tables within 2 deg" in md
    # the expected MAE per cell: the mean over the tables (roll +1.5 in "off": still within 2)
    assert summ["same"]["n_cells_expected_within"] == 6
    assert summ["off"]["n_cells_expected_within"] == 6
    assert summ["same"]["share_pairs_within"] == 1.0 and summ["off"]["share_pairs_within"] == 0.0
    # the held-out rows (set pitch 75): the thesis's own mean |error| there, ours beside it
    _, summ = study.lab_report({"same": two}, 2.0, held_out="pitch")
    h = summ["same"]["held_out"]["pitch"]
    assert h["thesis"] == pytest.approx((5.67 + 2.96 + 3.49) / 3) and h["mean"] == h["thesis"]


def test_settings_and_pipeline_options_refuse_unknown_keys():
    s = study.settings_from_mapping({"lab": {"repeats": 3, "rigs": ["thesis"]},
                                     "timing": {"enabled": False}})  # fmt: skip
    assert s.repeats == 3 and s.rigs == ("thesis",) and not s.timing
    assert not study.settings_from_mapping({"timing": False}).timing
    with pytest.raises(InputError, match="repeatz"):
        study.settings_from_mapping({"lab": {"repeatz": 3}})
    with pytest.raises(InputError, match="rigs"):
        study.settings_from_mapping({"lab": {"rigs": ["nope"]}})
    cfgs = p1.config_from_mapping({"name": "prototype1", "registration": "cpd", "eps_mm": 12})
    assert cfgs["cylinder"].registration == "cpd" and cfgs["cone"].eps_mm == 12
    assert cfgs["cone"].model_top_radius_mm == 25.0 and not cfgs["cone"].caps
    with pytest.raises(InputError, match=r"pipeline\.epsilon"):
        p1.config_from_mapping({"epsilon": 3})


def test_greenhouse_model_is_the_thesis_half_truncated_cone():
    m = p1.GREENHOUSE_MODEL.model
    # "80mm height and 50 and 30mm top and bottom diameter"
    assert (float(m.length), 2 * float(m.r_top), 2 * float(m.r_bottom)) == (80.0, 50.0, 30.0)
    pts = p1.model_samples(p1.GREENHOUSE_MODEL)
    assert np.all(pts[:, 0] <= 1e-9)  # the visible half only, no end discs


def test_scenario_in_the_dataset_format_through_the_pipeline(tmp_path):
    summ = s1.write_dataset(tmp_path, seed=0, repeats=1, rig="ideal", angles_deg=(75.0,),
                            n_greenhouse=0)  # fmt: skip
    assert summ["n_written"] == 1 and summ["n_failed"] == 0
    ds = io.open_dataset(tmp_path)
    m = ds.get("p1-lab-k0-r75-p75")
    assert m.metadata["scenario"] == "prototype1_lab" and m.metadata["set_roll_deg"] == 75.0
    assert m.ranges_mm.shape == (100, 682) and m.truth is not None
    run = p1.estimate_dataset(ds)
    row = run.rows.iloc[0]
    assert row.status == "ok" and row.method == "prototype1-icp"
    got = p1.table_angles(row.roll_deg, row.pitch_deg)
    np.testing.assert_allclose(got, [75.0, 75.0], atol=2.0)  # UG01 noise on the ideal rig
    assert row.err3d_m_mm < 10.0
    lab = study.lab_rows(study.with_metadata(run))
    assert tuple(lab.columns[3:9]) == p1.TABLE_3_1_COLUMNS


@pytest.mark.slow
def test_greenhouse_scene_fits_both_fruits(tmp_path):
    s1.write_dataset(tmp_path, seed=0, repeats=1, rig="ideal", angles_deg=(90.0,),
                     n_greenhouse=1)  # fmt: skip
    run = p1.estimate_dataset(io.open_dataset(tmp_path), keep_measurements=True)
    rows = study.with_metadata(run)
    gh = rows[rows.scenario == "prototype1_greenhouse"]
    assert len(gh) == 2 and set(gh.status) == {"ok"}
    for r in gh.itertuples():
        truth = run.measurements[r.measurement_id].truth.extra
        got = p1.table_angles(r.roll_deg, r.pitch_deg)
        want = [truth["true_roll_deg"], truth["true_pitch_deg"]]
        np.testing.assert_allclose(got, want, atol=4.0)  # a cone fitted to a pepper-like fruit
        assert r.err3d_m_mm < 10.0


@pytest.mark.slow
def test_study_writes_table_3_1_and_the_greenhouse_fits(tmp_path):
    s = study.settings_from_mapping(dict(seed=0, repeats=1, rigs=["ideal"], angles_deg=[90],
                                         cache_dir=str(tmp_path / "cache"), subset_points=500,
                                         progress=False))  # fmt: skip
    study.run(s, tmp_path)
    table = pd.read_csv(tmp_path / "table_3_1.csv")
    assert tuple(table.columns) == ("source", "table", *p1.TABLE_3_1_COLUMNS)
    assert set(table.source) == {"thesis", "ideal (icp)"}
    md = (tmp_path / "table_3_1.md").read_text()
    assert "89.57" in md and "tables within 2 deg" in md  # the thesis's (90, 90) row beside ours
    gh = (tmp_path / "greenhouse.md").read_text()
    assert "0.9953" in gh and "-103.54" in gh  # the thesis's printed R_1, T_1
    timing = pd.read_csv(tmp_path / "dbscan_timing.csv")
    assert list(timing.thesis_s) == [654.83, 4.61, 4.61]
    assert (tmp_path / "fig_3_6_front.png").stat().st_size > 10_000


@pytest.mark.slow
def test_commands_simulate_estimate_and_tables_on_a_tiny_dataset(tmp_path):
    from pepperjax_apps import cli

    data = tmp_path / "data"
    sim = ["simulate", "prototype1", f"out_dir={data}", "scenario.repeats=1",
           "scenario.set_angles_deg=[60]", "n_fruits=0", "progress=false"]  # fmt: skip
    assert cli.main(sim) == 0
    est = ["estimate", "pipeline=prototype1", f"dataset.path={data}",
           f"hydra.run.dir={tmp_path / 'est'}", "progress=false"]  # fmt: skip
    assert cli.main(est) == 0
    rows = pd.read_parquet(tmp_path / "est" / "results.parquet")
    assert list(rows.method) == ["prototype1-icp"] and list(rows.status) == ["ok"]
    assert rows.err3d_m_mm.iloc[0] < 15.0  # the thesis-like rig (the scenario's default)
    out = tmp_path / "tab"
    tab = ["tables", "scenario=prototype1", f"dataset.path={data}", f"hydra.run.dir={out}",
           "+prototype1.timing=false", "progress=false"]  # fmt: skip
    assert cli.main(tab) == 0
    table = pd.read_csv(out / "table_3_1.csv")
    assert tuple(table.columns) == ("source", "table", *p1.TABLE_3_1_COLUMNS)
    assert set(table.source) == {"thesis", "thesis (icp)"} and len(table) == 9 + 1
    assert cli.main(["simulate", "prototype1", f"out_dir={data}", "scenario.rig=nope"]) != 0


def _synthetic_bank(rng, levels, K, sigma, means):
    rows = []
    for level in levels:
        for (r, p), (mr, mp) in means.items():
            sr, sp = sigma(level)
            for k in range(K):
                rows.append(dict(slice_sd_mm=level, repeat=k, status="ok", set_roll_deg=r,
                                 set_pitch_deg=p, err_roll_deg=mr + sr * rng.standard_normal(),
                                 err_pitch_deg=mp + sp * rng.standard_normal()))  # fmt: skip
    return pd.DataFrame(rows)


def test_rig_fit_recovers_known_parameters_from_simulated_tables():
    # the fit's own model, known values: slice level 2, offset (1.5, -3.0), spread (2.0, 1.5);
    # the pipeline's error std grows with the slice level (pitch faster), per-setting means
    rng = np.random.default_rng(11)
    grid = [(r, p) for r in s1.SET_ANGLES_DEG for p in s1.SET_ANGLES_DEG]
    means = {rp: tuple(rng.normal(scale=0.7, size=2)) for rp in grid}

    def sigma(level):
        return 0.5 + 0.1 * level, 0.6 + 0.6 * level

    bank = _synthetic_bank(rng, (0.0, 2.0, 4.0), 30, sigma, means)
    b, sd, level = np.array([1.5, -3.0]), np.array([2.0, 1.5]), 2.0
    rows = []
    for k in range(40):  # 40 tables of 9 scans
        for r, p in grid:
            g = np.array(means[(r, p)]) + np.array(sigma(level)) * rng.standard_normal(2)
            e = -(b + sd * rng.standard_normal(2)) + g
            rows.append(dict(set_roll_deg=r, set_pitch_deg=p, err_roll_deg=e[0],
                             err_pitch_deg=e[1], repeat=k))  # fmt: skip
    table = pd.DataFrame(rows)
    for split in ("pitch", None):
        fit = study.fit_rig(table, bank, split=split)
        assert fit.slice_sd_mm == level
        np.testing.assert_allclose(fit.bias_deg, b, atol=0.4)
        np.testing.assert_allclose(fit.sd_deg, sd, atol=0.4)
    # the held-out rows (set pitch 75) are predicted, not fitted
    fit = study.fit_rig(table, bank, split="pitch")
    assert len(fit.held_rows) == 120 and set(fit.held_rows.set_pitch_deg) == {75.0}
    assert set(fit.fit_rows.set_pitch_deg) == {90.0, 60.0}
    z = (fit.predicted.thesis_err_pitch_deg - fit.predicted.pred_mean_pitch_deg) / (
        fit.predicted.pred_sd_pitch_deg
    )
    assert abs(z.mean()) < 0.3 and 0.8 < z.std() < 1.2  # calibrated on the held-out rows
    with pytest.raises(InputError, match="split"):
        study.fit_rig(table, bank, split="yaw")


def test_rig_fit_recovers_an_error_shared_per_set_angle():
    # the fit's model with the shared term: 60 tables, each drawing one roll error per set roll
    # and one pitch error per set pitch (tau (2.5, 0)), on top of offset and per-scan spread
    rng = np.random.default_rng(12)
    grid = [(r, p) for r in s1.SET_ANGLES_DEG for p in s1.SET_ANGLES_DEG]
    means = {rp: tuple(rng.normal(scale=0.7, size=2)) for rp in grid}
    bank = _synthetic_bank(rng, (0.0,), 30, lambda level: (0.5, 0.6), means)
    b, sd, tau = np.array([1.0, 4.0]), np.array([1.5, 1.0]), np.array([2.5, 0.0])
    rows = []
    for k in range(60):
        u = {(a, v): tau[a] * rng.standard_normal() for a in (0, 1) for v in s1.SET_ANGLES_DEG}
        for r, p in grid:
            g = np.array(means[(r, p)]) + np.array([0.5, 0.6]) * rng.standard_normal(2)
            e = -(b + np.array([u[(0, r)], u[(1, p)]]) + sd * rng.standard_normal(2)) + g
            rows.append(dict(set_roll_deg=r, set_pitch_deg=p, err_roll_deg=e[0],
                             err_pitch_deg=e[1], repeat=k))  # fmt: skip
    table = pd.DataFrame(rows)
    fit = study.fit_rig(table, bank, split=None, level_effect=True)
    np.testing.assert_allclose(fit.bias_deg, b, atol=0.6)
    np.testing.assert_allclose(fit.sd_deg, sd, atol=0.3)
    np.testing.assert_allclose(fit.level_sd_deg, tau, atol=0.5)
    # without the term the shared part is read as per-scan spread: the same total
    flat = study.fit_rig(table, bank, split=None, level_effect=False)
    assert flat.level_sd_deg == (0.0, 0.0)
    assert abs(flat.sd_deg[0] - np.hypot(*fit.sd_deg[:1], fit.level_sd_deg[0])) < 0.3
    # held out (set pitch 75): roll rows share their table's set-roll error with fitted rows, so
    # the prediction uses it (BLUP) and is calibrated; more likely than the model without it
    fit = study.fit_rig(table, bank, split="pitch", level_effect=True)
    pr = fit.predicted
    z = (pr.thesis_err_roll_deg - pr.pred_mean_roll_deg) / pr.pred_sd_roll_deg
    assert abs(z.mean()) < 0.3 and 0.8 < z.std() < 1.2
    assert (pr.pred_sd_roll_deg < study.fit_rig(table, bank, split="pitch").predicted
            .pred_sd_roll_deg).all()  # fmt: skip
    assert fit.profile.loglik.max() > flat.profile.loglik.max()
    h = study._held_out_mae(pr)
    assert h["roll"]["pred_lo"] < h["roll"]["pred_mean"] < h["roll"]["pred_hi"]


def test_shared_manipulator_error_per_set_angle_in_the_twin():
    # no shared term: the scans of a table draw exactly as before (zero offsets)
    assert set(s1.level_offsets(3, 0, s1.SET_ANGLES_DEG, s1.RIGS["ideal"]).values()) == {0.0}
    rig = s1.Prototype1Rig(servo_bias_deg=(1.0, -2.0), servo_sd_axes_deg=(0.0, 0.0),
                           servo_level_sd_deg=(3.0, 0.0))  # fmt: skip
    off = s1.level_offsets(5, 1, s1.SET_ANGLES_DEG, rig)
    assert off == s1.level_offsets(5, 1, (60.0, 90.0, 75.0), rig)  # order-free draws
    assert all(off[(1, a)] == 0.0 for a in s1.SET_ANGLES_DEG)
    assert len({off[(0, a)] for a in s1.SET_ANGLES_DEG}) == 3
    assert off != s1.level_offsets(5, 2, s1.SET_ANGLES_DEG, rig)  # drawn anew per table
    m = s1.lab_measurement(75.0, 60.0, rng=np.random.default_rng(8), rig=rig,
                           level_offset_deg=(off[(0, 75.0)], 0.0))  # fmt: skip
    assert m.true_roll_deg == 75.0 + 1.0 + off[(0, 75.0)] and m.true_pitch_deg == 58.0
    with pytest.raises(InputError, match="servo_level_sd_deg"):
        s1.Prototype1Rig(servo_level_sd_deg=(-1.0, 0.0))


def test_manipulator_spread_per_axis():
    rig = s1.Prototype1Rig(servo_bias_deg=(1.0, -2.0), servo_sd_axes_deg=(0.0, 3.0))
    m = s1.lab_measurement(75.0, 60.0, rng=np.random.default_rng(8), rig=rig)
    assert m.true_roll_deg == 76.0 and m.true_pitch_deg != 58.0
    assert s1.RIGS["thesis"].sources["servo_sd_axes_deg"].startswith("fitted")
    with pytest.raises(InputError, match="servo_sd_axes_deg"):
        s1.Prototype1Rig(servo_sd_axes_deg=(1.0, -1.0))


@pytest.mark.slow
def test_rig_fit_recovers_a_simulated_rig():
    # the real pipeline: a bank at slice levels 0 and 6 mm (one setting), and 8 one-setting
    # tables of a rig with offset (2, -3) deg and 6 mm slice offsets
    bank = study.estimation_bank(seed=21, repeats=4, slice_sd_mm=(0.0, 6.0), angles_deg=(75.0,))
    rig = s1.RIGS["thesis-assumed"].with_values(servo_bias_deg=(2.0, -3.0), slice_sd_mm=6.0,
                                                 servo_sd_axes_deg=(0.0, 0.0))  # fmt: skip
    table = s1.lab_study(seed=22, repeats=8, rig=rig, angles_deg=(75.0,))
    fit = study.fit_rig(table, bank, split=None)
    np.testing.assert_allclose(fit.bias_deg, [2.0, -3.0], atol=1.5)
    # the total pitch spread is the pipeline's own at 6 mm (the level itself is only bounded)
    own = bank[bank.slice_sd_mm == 6.0].err_pitch_deg.std()
    best = fit.profile.set_index("slice_sd_mm").loc[fit.slice_sd_mm]
    assert 0.5 * own < np.sqrt(best.V_pitch) < 2.0 * own
