"""Rigid-motion error sources applied post hoc, the truth rules, and the fit recovering them."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pepperjax import frames, rigfit
from pepperjax.evaluation import _truth

_ANGLES = (-45.0, -15.0, 0.0, 15.0, 45.0)


def _table(n_fruits=4, bias=(3.0, -2.0, 4.0), seed=0) -> pd.DataFrame:
    """A synthetic signed table: estimates off the exact cutting point by a fixed bias + noise."""
    rng = np.random.default_rng(seed)
    p = frames.PlatformParams()
    rows = []
    for method in ("affine", "rigid"):
        for f in range(n_fruits):
            l3 = 15.0 + 85.0 + 10.0 + rng.normal(0, 3)
            for b in _ANGLES:
                for a in _ANGLES:
                    ar, br = np.deg2rad(a) + np.pi / 2, np.deg2rad(b) + np.pi / 2
                    nom = np.asarray(frames.eq_3_25(ar, br, p.l1, p.l2, l3))
                    cp_m = np.asarray(frames.measurement_from_platform(nom[None], p))[0]
                    est = cp_m + np.asarray(bias) + rng.normal(0, 1.0, 3)
                    rows.append(dict(
                        measurement_id=f"m{f}{a}{b}", method=method, fruit=f, alpha_deg=a,
                        beta_deg=b, l1=p.l1, l2=p.l2, tip_offset=p.tip_offset, l3=l3,
                        base_x=p.base[0], base_y=p.base[1], base_z=p.base[2],
                        est_x=est[0], est_y=est[1], est_z=est[2],
                        code_x=-20.0, code_y=0.0, code_z=0.0,
                        nom_x=nom[0], nom_y=nom[1], nom_z=nom[2],
                    ))  # fmt: skip
    return pd.DataFrame(rows)


def test_zero_motion_gives_the_plain_errors_and_an_offset_moves_them():
    t = _table()
    zero = rigfit.apply_motion(t, {})
    # no motion: |est - truth| in P, i.e. the bias permuted to P (x_P = y_M, y_P = z_M, z_P = x_M)
    np.testing.assert_allclose(zero[["ex_mm", "ey_mm", "ez_mm"]].mean(), [2.0, 4.0, 3.0], atol=0.4)
    moved = rigfit.apply_motion(t, {"platform_offset_mm": (0.0, 0.0, 5.0)})  # 5 mm up in M
    np.testing.assert_allclose(moved["ey_mm"].mean(), 9.0, atol=0.4)  # y_P = z_M
    np.testing.assert_allclose(moved["ex_mm"], zero["ex_mm"], atol=1e-3)
    # a range bias moves the estimate along the beam to the fruit (~ +x_M = z_P in front)
    far = rigfit.apply_motion(t, {"range_bias_mm": 10.0})
    front = (t["alpha_deg"] == 0) & (t["beta_deg"] == 0)
    np.testing.assert_allclose(far.loc[front, "ez_mm"].mean(), 13.0, atol=1.5)
    # the code's cutting point: 20 mm towards the sensor (-x_M = -z_P)
    code = rigfit.apply_motion(t, {}, code=True)
    np.testing.assert_allclose(code["ez_mm"].mean(), 17.0, atol=0.5)


def test_a_servo_offset_is_a_rotation_of_the_chain():
    t = _table(n_fruits=1, bias=(0.0, 0.0, 0.0))
    e = rigfit.apply_motion(t, {"servo_bias_deg": (0.0, 2.0)})
    # beta about x_P: at (0, 0) the cutting point swings l23 * 2 deg along z_P
    r = t[(t["alpha_deg"] == 0) & (t["beta_deg"] == 0)].iloc[0]
    l23 = r["l2"] + r["l3"]
    got = e[(e["alpha_deg"] == 0) & (e["beta_deg"] == 0)]["ez_mm"].mean()
    assert got == pytest.approx(l23 * np.deg2rad(2.0), abs=1.5)


@pytest.mark.slow
def test_fit_recovers_known_rigid_motions():
    t = _table(n_fruits=2)
    truth = {"platform_offset_mm": (2.0, -3.0, 4.0), "servo_bias_deg": (1.5, -1.0),
             "platform_rot_deg": (0.0, 0.0, 1.0)}  # fmt: skip
    rows = rigfit.apply_motion(t, truth)
    cells = rigfit.cell_table(rows)
    cells = cells[cells["axis"] != "total"].assign(std=cells["std"].fillna(1.0))
    zero_sds = dict.fromkeys(("range_bias_mm", "range_bias_fruit_sd_mm", "mount_tilt_sd_deg",
                              "mount_shift_sd_mm", "servo_sd_deg"), 0.0)  # fmt: skip
    res = rigfit.fit(t, cells, keep=lambda m, b, a: True, code=False, model_sd=0.3,
                     fixed=zero_sds)  # fmt: skip
    v = res.values
    # identified: the offsets across and up, the alpha servo, the yaw. An offset along x_M, a
    # tilt about y_M and the beta servo all move the cutting point along x_M at nearly the same
    # height: only their sum is identified, checked through the prediction below
    np.testing.assert_allclose(v["platform_offset_mm"][1:], truth["platform_offset_mm"][1:],
                               atol=1.0)  # fmt: skip
    assert v["servo_bias_deg"][0] == pytest.approx(truth["servo_bias_deg"][0], abs=0.4)
    assert v["platform_rot_deg"][2] == pytest.approx(1.0, abs=0.4)
    # held-out cells are predicted with the fitted values far better than with none
    keep = lambda m, b, a: a > 0  # noqa: E731
    fitted = rigfit.rmse_by_axis(rigfit.apply_motion(t, v), cells, keep)
    none = rigfit.rmse_by_axis(rigfit.apply_motion(t, {}), cells, keep)
    assert fitted["rmse_mm"].max() < 0.6 < none["rmse_mm"].max()


def test_code_offset_points_towards_the_sensor_and_rules_recompute_errors():
    class _Fit:
        method = "rigid"
        R, s, B = np.eye(3), 1.1, 1.1 * np.eye(3)

    class _Cone:
        r_top = 20.0

    off = _truth.code_offset(_Fit(), _Cone())
    np.testing.assert_allclose(off, [-22.0, 0.0, 0.0])  # s r_top in front of the axis (-x_M)
    rows = pd.DataFrame(dict(cp_x=[1.0], cp_y=[2.0], cp_z=[3.0], true_x=[1.0], true_y=[2.0],
                             true_z=[3.0], code_x=[0.0], code_y=[0.0], code_z=[-22.0],
                             true_nom_x=[4.0], true_nom_y=[2.0], true_nom_z=[3.0],
                             ex_mm=[0.0], ey_mm=[0.0], ez_mm=[0.0], total_mm=[0.0]))  # fmt: skip
    assert _truth.apply_rules(rows) is rows
    c = _truth.apply_rules(rows, stem="code")
    assert c["ez_mm"].iloc[0] == pytest.approx(22.0)
    assert c["total_mm"].iloc[0] == pytest.approx(22.0)
    n = _truth.apply_rules(rows, truth="nominal")
    assert n["ex_mm"].iloc[0] == pytest.approx(3.0) and n["ez_mm"].iloc[0] == 0.0
    with pytest.raises(Exception, match=r"evaluation\.truth"):
        _truth.apply_rules(rows, truth="set")
    with pytest.raises(Exception, match=r"stem\.definition.*r_top"):  # not NaN errors in silence
        _truth.with_rules(rows, [], {}, object(), stem="code")
    _truth.check_stem_model("code", _Cone())  # the cone has r_top: accepted


def test_rig_config_selects_the_dataset_and_the_rules():
    from hydra import compose, initialize_config_dir

    from pepperjax.config import register
    from pepperjax.config import to_plain as to_container
    from pepperjax.evaluation._truth import resolve_rules
    from pepperjax.sim import profiles
    from pepperjax_apps.cli import config_dir

    register()

    def rules(overrides):
        with initialize_config_dir(config_dir=str(config_dir()), version_base="1.3"):
            cfg = compose("tables", overrides=overrides)
        rig = profiles.from_config(to_container(cfg.rig))
        return rig, resolve_rules(cfg.evaluation.truth, cfg.stem.definition, rig)

    ideal, r = rules([])
    assert ideal.is_ideal and r == ("exact", "axis")
    assert profiles.dataset_options(ideal) == {}  # the old cache key
    thesis, r = rules(["rig=thesis"])
    assert thesis == profiles.THESIS and r == ("nominal", "code")
    assert profiles.dataset_options(thesis)["rig"]["scan_offset_mm"] == 40.0
    _, r = rules(["rig=thesis", "evaluation.truth=exact", "stem.definition=axis"])
    assert r == ("exact", "axis")
    tweaked, _ = rules(["rig=thesis", "+rig.values.slice_sd_mm=3.5"])
    assert tweaked.slice_sd_mm == 3.5


def test_replicas_draw_their_own_random_effects_and_signed_cells_read_the_sign():
    t = _table(n_fruits=2, bias=(0.0, 0.0, 0.0))
    rep = rigfit.replicate(t, 3)
    assert len(rep) == 3 * len(t) and rep["draw"].nunique() == 3 * 2
    rows = rigfit.apply_motion(rep, {"mount_shift_sd_mm": 5.0})
    # the same fruit moves differently in each replica, along the link (y_P up at (0, 0))
    front = rows[(rows["alpha_deg"] == 0) & (rows["beta_deg"] == 0) & (rows["fruit"] == 0)]
    assert front["sy_mm"].std() > 1.0
    np.testing.assert_allclose(np.abs(rows["sy_mm"]), rows["ey_mm"], atol=1e-6)
    cells = rigfit.cell_table(rows, reading="signed")
    absc = rigfit.cell_table(rows, reading="abs")
    ey_s = cells[cells["axis"] == "ey"]
    ey_a = absc[absc["axis"] == "ey"]
    # |mean e| <= mean |e|; the signed spread is the larger one
    assert (ey_s["mean"].to_numpy() <= ey_a["mean"].to_numpy() + 1e-9).all()
    assert ey_s["std"].mean() > ey_a["std"].mean()
    tot = cells[cells["axis"] == "total"]["mean"].to_numpy()
    np.testing.assert_allclose(tot, absc[absc["axis"] == "total"]["mean"].to_numpy())
    with pytest.raises(Exception, match="reading"):
        rigfit.cell_table(rows, reading="square")


@pytest.mark.slow
@pytest.mark.parametrize("reading", ["abs", "signed"])
def test_spread_fit_recovers_known_random_effect_stds(reading):
    t = _table(n_fruits=3, bias=(0.0, 0.0, 0.0))
    truth = {"servo_sd_deg": 2.0, "mount_shift_sd_mm": 6.0, "range_bias_fruit_sd_mm": 4.0,
             "mount_tilt_sd_deg": 0.0}  # fmt: skip
    # the "thesis" table: cell means and stds over many realisations drawn apart from the fit's
    cells = rigfit.cell_table(rigfit.apply_motion(rigfit.replicate(t, 40), truth, seed=99),
                              reading)  # fmt: skip
    fixed = {"range_bias_mm": 0.0, "platform_rot_deg": (0.0, 0.0, 0.0),
             "platform_offset_mm": (0.0, 0.0, 0.0), "servo_bias_deg": (0.0, 0.0),
             "mount_shift_mm": 0.0, "mount_tilt_sd_deg": 0.0}  # fmt: skip
    start = {"servo_sd_deg": 0.5, "mount_shift_sd_mm": 2.0, "range_bias_fruit_sd_mm": 2.0}
    res = rigfit.fit(t, cells, keep=lambda m, b, a: True, code=False, model_sd=0.3, init=start,
                     fixed=fixed, spread=True, reading=reading, n_rep=12, seed=3)  # fmt: skip
    v = res.profile_values()
    assert res.spread and res.reading == reading
    assert v["servo_sd_deg"] == pytest.approx(2.0, rel=0.25)
    assert v["mount_shift_sd_mm"] == pytest.approx(6.0, rel=0.25)
    assert v["range_bias_fruit_sd_mm"] == pytest.approx(4.0, rel=0.35)
    # the means alone (no spread targets) leave the stds where they start
    means_only = rigfit.fit(t, cells, keep=lambda m, b, a: True, code=False, model_sd=0.3,
                            init=start, fixed={**fixed, **start}, n_rep=1)  # fmt: skip
    assert means_only.values["servo_sd_deg"] == pytest.approx(0.5)


def test_shares_from_cells_reproduce_the_thesis_table_3_3_from_its_table_3_2():
    # a normal N(10, 5) cell: P(|e| < 15) = Phi(1) - Phi(-5)
    from scipy.stats import norm

    one = pd.DataFrame(dict(method=["affine"], axis=["total"], mean=[10.0], std=[5.0]))
    got = rigfit.shares_from_cells(one, limits=(15.0,))
    assert got.pct.iloc[0] == pytest.approx(100 * (norm.cdf(1.0) - norm.cdf(-5.0)))
    # the thesis's own cells imply its Table 3-3 totals within 4 points (the package's data copy)
    from pepperjax.evaluation import thesis_table

    cells = rigfit.thesis_cells(thesis_table("3-2"))
    t33 = thesis_table("3-3").set_index("limit_mm")
    s = rigfit.shares_from_cells(cells).set_index(["method", "limit_mm"]).pct
    for lim in (25.0, 20.0, 15.0):
        assert s["affine", lim] == pytest.approx(t33.loc[lim, "aff_total_pct"], abs=4.0)
        assert s["rigid", lim] == pytest.approx(t33.loc[lim, "rig_total_pct"], abs=4.0)


def test_a_view_table_reads_the_error_at_the_true_servo_angle():
    # an estimator whose error in the top link's frame is 0.1 mm per degree of beta along x_link
    t = _table(n_fruits=2)
    m2p = np.asarray(frames.M_TO_P, float)
    link, _, _ = rigfit._link_frame(np.deg2rad(t.alpha_deg.to_numpy()),
                                    np.deg2rad(t.beta_deg.to_numpy()),
                                    t.l1.to_numpy(), t.l2.to_numpy(), 0.0)  # fmt: skip
    R0 = m2p.T @ np.asarray(link, float)
    true_m = (
        t[["nom_x", "nom_y", "nom_z"]].to_numpy() @ m2p
        + t[["base_x", "base_y", "base_z"]].to_numpy()
    )
    want = np.stack([0.1 * t.beta_deg.to_numpy(), 0 * t.beta_deg, 0 * t.beta_deg], 1)
    t[["est_x", "est_y", "est_z"]] = true_m + np.einsum("nij,nj->ni", R0, want)
    assert np.allclose(rigfit._link_errors(t)[0], want, atol=1e-6)
    # on the grid's own poses (no servo error) the view changes nothing
    a = rigfit.apply_motion(t, {}, seed=1)
    b = rigfit.apply_motion(t, {}, seed=1, view=t)
    assert np.allclose(a[["sx_mm", "sy_mm", "sz_mm"]], b[["sx_mm", "sy_mm", "sz_mm"]], atol=1e-3)
    # a 10 deg beta servo offset reads the error 10 deg further (1 mm more along x_link),
    # past the grid's edge by linear extrapolation
    v = {"servo_bias_deg": (0.0, 10.0)}
    a = rigfit.apply_motion(t, v, seed=1)
    b = rigfit.apply_motion(t, v, seed=1, view=t)
    d = b[["sx_mm", "sy_mm", "sz_mm"]].to_numpy() - a[["sx_mm", "sy_mm", "sz_mm"]].to_numpy()
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0, atol=2e-3)
