"""Tests of pepperjax.cpd: pycpd oracle, pose recovery, masks, batching, bad input, gradients."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pycpd import AffineRegistration, RigidRegistration
from scipy.spatial.transform import Rotation

from pepperjax import InputError
from pepperjax.cpd import Affine, CPDResult, Rigid, SolverCode, register, register_batch

RIG_OFFSET = np.array([400.0, -30.0, 250.0])  # fruit ~400 mm in front of the rig (mm)

PAD = 512  # most tests pad to this size (with masks) so that jit compilations are shared


def fit(X, Y, method="rigid", **kw) -> CPDResult:
    """register() on inputs padded to PAD rows (exercises the masks; shares compilations)."""
    X, Y = np.asarray(X), np.asarray(Y)
    n, m = len(X), len(Y)
    assert n <= PAD and m <= PAD
    dt = np.float64 if jax.config.jax_enable_x64 else np.float32
    Xp = np.concatenate([X, np.full((PAD - n, 3), 7.0)]).astype(dt)
    Yp = np.concatenate([Y, np.full((PAD - m, 3), -3.0)]).astype(dt)
    return register(Xp, Yp, method, x_mask=np.arange(PAD) < n, y_mask=np.arange(PAD) < m, **kw)


# ---------------------------------------------------------------- test surfaces (self-contained)
def half_cone(n: int, r_bottom=15.0, r_top=20.0, length=80.0) -> np.ndarray:
    """Visible half (x <= 0) of a truncated cone as an n x n height field; off-surface dropped."""
    y, z = np.meshgrid(np.linspace(-r_top, r_top, n), np.linspace(0.0, length, n))
    r = r_bottom + (r_top - r_bottom) * z / length
    keep = np.abs(y) <= r
    x = -np.sqrt(np.clip(r**2 - y**2, 0.0, None))
    return np.stack([x, y, z], -1)[keep]


def blob(n: int, seed: int = 0) -> np.ndarray:
    """An asymmetric closed blob surface (ellipsoid 20 x 30 x 45 mm with a bump), n points."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    bump = 1.0 + 0.35 * np.exp(-8.0 * np.sum((u - [0.6, 0.6, 0.5]) ** 2, axis=1))
    return u * np.array([20.0, 30.0, 45.0]) * bump[:, None]


def posed(Y, R, s, t, noise, rng):
    return s * Y @ R.T + t + rng.normal(scale=noise, size=Y.shape)


def rot_err_deg(Ra, Rb) -> float:
    return float(np.degrees(Rotation.from_matrix(np.asarray(Ra) @ np.asarray(Rb).T).magnitude()))


# ---------------------------------------------------------------- pycpd oracle
@pytest.mark.parametrize("w", [0.0, 0.1])
def test_rigid_matches_pycpd(w):
    rng = np.random.default_rng(1)
    Y = blob(300, seed=2)
    R = Rotation.from_euler("xyz", [20, -10, 30], degrees=True).as_matrix()
    X = posed(Y, R, 1.1, [5.0, -3.0, 2.0], 1.0, rng)[:280]
    n_it = 20
    ref = RigidRegistration(X=X, Y=Y, w=w, max_iterations=n_it, tolerance=0.0)
    ref.register()
    ours = fit(X, Y, "rigid", w=w, max_iter=n_it, tol=0.0, normalize=False)
    assert int(ours.n_iter) == n_it == ref.iteration
    np.testing.assert_allclose(ours.R, ref.R.T, atol=2e-5)  # pycpd: TY = s Y R + t
    np.testing.assert_allclose(ours.s, ref.s, rtol=2e-5)
    np.testing.assert_allclose(ours.t, ref.t.ravel(), atol=2e-3)
    np.testing.assert_allclose(ours.sigma2, ref.sigma2, rtol=1e-3)  # float32 cancellation
    np.testing.assert_allclose(ours.apply(Y.astype(np.float32)), ref.TY, atol=2e-3)


@pytest.mark.parametrize("w", [0.0, 0.2])
def test_affine_matches_pycpd(w):
    rng = np.random.default_rng(3)
    Y = blob(250, seed=4)
    A = np.array([[1.1, 0.1, 0.0], [-0.05, 0.9, 0.1], [0.0, 0.05, 1.2]])
    X = posed(Y, A, 1.0, [2.0, 1.0, -4.0], 1.0, rng)[:240]
    n_it = 15
    ref = AffineRegistration(X=X, Y=Y, w=w, max_iterations=n_it, tolerance=0.0)
    ref.register()
    ours = fit(X, Y, "affine", w=w, max_iter=n_it, tol=0.0, normalize=False)
    np.testing.assert_allclose(ours.B, ref.B.T, atol=5e-5)  # pycpd: TY = Y B + t
    np.testing.assert_allclose(ours.t, ref.t.ravel(), atol=3e-3)
    np.testing.assert_allclose(ours.sigma2, ref.sigma2, rtol=1e-3)


def test_normalized_mode_matches_pycpd_on_normalized_data():
    """Default mode = pycpd run on data normalized as cpd_normalize, converted back."""
    rng = np.random.default_rng(5)
    Y = half_cone(20)
    R = Rotation.from_euler("xyz", [10, 20, -15], degrees=True).as_matrix()
    X = posed(Y, R, 0.9, RIG_OFFSET, 2.0, rng)
    cx, cy = X.mean(0), Y.mean(0)
    ax = np.sqrt(np.mean(np.sum((X - cx) ** 2, 1)))
    ay = np.sqrt(np.mean(np.sum((Y - cy) ** 2, 1)))
    ref = RigidRegistration(X=(X - cx) / ax, Y=(Y - cy) / ay, max_iterations=25, tolerance=0.0)
    ref.register()
    s_ref = ref.s * ax / ay
    t_ref = ax * ref.t.ravel() + cx - s_ref * ref.R.T @ cy
    ours = fit(X, Y, max_iter=25, tol=0.0)
    np.testing.assert_allclose(ours.R, ref.R.T, atol=3e-5)
    np.testing.assert_allclose(ours.s, s_ref, rtol=3e-5)
    np.testing.assert_allclose(ours.t, t_ref, atol=5e-3)
    np.testing.assert_allclose(ours.sigma2, ref.sigma2 * ax**2, rtol=1e-3)


# ---------------------------------------------------------------- pose recovery (properties)
rotvecs = st.tuples(
    st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(0.0, np.radians(45.0))
).filter(lambda v: np.linalg.norm(v[:3]) > 0.1)


@settings(max_examples=6)
@given(rv=rotvecs, scale=st.floats(0.8, 1.25), outliers=st.booleans(), seed=st.integers(0, 99))
def test_rigid_recovers_pose(rv, scale, outliers, seed):
    rng = np.random.default_rng(seed)
    axis = np.array(rv[:3]) / np.linalg.norm(rv[:3])
    R = Rotation.from_rotvec(axis * rv[3]).as_matrix()
    Y = blob(500, seed=7)
    X = posed(Y, R, scale, RIG_OFFSET, 2.0, rng)
    w = 0.0
    if outliers:  # 20 % uniform clutter in the box around the fruit, fixed shape
        k = 100
        lo, hi = X.min(0) - 20, X.max(0) + 20
        X = np.concatenate([X[: 500 - k], rng.uniform(lo, hi, size=(k, 3))])
        w = 0.2
    res = fit(X, Y, w=w, max_iter=150, tol=1e-7)
    assert bool(res.ok)
    assert rot_err_deg(res.R, R) < 2.0
    assert abs(float(res.s) / scale - 1.0) < 0.02
    np.testing.assert_allclose(res.t, RIG_OFFSET, atol=4.0)


@settings(max_examples=3)
@given(rv=rotvecs, seed=st.integers(0, 99))
def test_affine_recovers_anisotropic_map(rv, seed):
    rng = np.random.default_rng(seed)
    axis = np.array(rv[:3]) / np.linalg.norm(rv[:3])
    B = Rotation.from_rotvec(axis * rv[3]).as_matrix() @ np.diag([1.1, 0.9, 1.05])
    Y = blob(300, seed=8)
    X = Y @ B.T + RIG_OFFSET + rng.normal(scale=2.0, size=Y.shape)
    res = fit(X, Y, "affine", max_iter=150, tol=1e-7)
    assert bool(res.ok)
    np.testing.assert_allclose(res.B, B, atol=0.05)
    np.testing.assert_allclose(res.t, RIG_OFFSET, atol=4.0)
    np.testing.assert_allclose(np.linalg.det(res.R), 1.0, atol=1e-5)
    np.testing.assert_allclose(res.s, np.cbrt(np.linalg.det(B)), rtol=0.02)


def test_half_cone_at_rig_distance():
    rng = np.random.default_rng(11)
    Y = half_cone(24)
    R = Rotation.from_euler("xyz", [15, -20, 10], degrees=True).as_matrix()
    X = posed(Y, R, 1.1, RIG_OFFSET, 2.0, rng)
    res = fit(X, Y, max_iter=100, tol=1e-7)
    assert int(res.status) == SolverCode.OK and bool(res.converged)
    assert rot_err_deg(res.R, R) < 2.0
    assert abs(float(res.s) - 1.1) < 0.02
    np.testing.assert_allclose(res.B, res.s * res.R, atol=1e-5)
    assert 2.0 < float(res.sigma2) < 6.0  # noise variance 3 * (2 mm)^2 / 3


# ---------------------------------------------------------------- masks, batching, strategies
def test_masked_padding_equals_unpadded():
    rng = np.random.default_rng(12)
    Y = blob(200, seed=9)
    X = posed(Y, Rotation.from_euler("z", 25, degrees=True).as_matrix(), 1.0, RIG_OFFSET, 2.0,
              rng)[:180]
    ref = fit(X, Y, w=0.1, max_iter=40, tol=0.0)
    Xp = np.concatenate([X[:90], np.full((37, 3), np.nan), X[90:], rng.normal(size=(5, 3))])
    xm = np.r_[np.ones(90), np.zeros(37), np.ones(90), np.zeros(5)].astype(bool)
    Yp = np.concatenate([1e4 + Y, Y])
    ym = np.r_[np.zeros(200), np.ones(200)].astype(bool)
    pad = register(Xp, Yp, w=0.1, max_iter=40, tol=0.0, x_mask=xm, y_mask=ym, block_size=64)
    for f in ("R", "s", "t", "B", "sigma2"):
        np.testing.assert_allclose(getattr(pad, f), getattr(ref, f), rtol=1e-4, atol=2e-3)
    assert int(pad.status) == int(ref.status) == SolverCode.OK


def test_batch_equals_loop():
    rng = np.random.default_rng(13)
    Ys, Xs, xms, yms = [], [], [], []
    for i, (n_valid, angle) in enumerate([(150, 10.0), (120, -30.0), (90, 40.0)]):
        Y = blob(150, seed=20 + i)
        X = posed(Y, Rotation.from_euler("y", angle, degrees=True).as_matrix(), 1.05,
                  RIG_OFFSET, 1.0, rng)
        xm = np.arange(150) < n_valid
        Xs.append(np.where(xm[:, None], X, 0.0))
        Ys.append(Y)
        xms.append(xm)
        yms.append(np.ones(150, bool))
    batch = register_batch(np.stack(Xs), np.stack(Ys), np.stack(xms), np.stack(yms), "affine",
                           max_iter=50)
    assert isinstance(batch, CPDResult) and batch.t.shape == (3, 3)
    for i in range(3):
        one = register(Xs[i], Ys[i], "affine", x_mask=xms[i], max_iter=50)
        np.testing.assert_allclose(batch.B[i], one.B, atol=1e-4)
        np.testing.assert_allclose(batch.t[i], one.t, atol=1e-2)
        assert int(batch.n_iter[i]) == int(one.n_iter)


def test_method_object_and_jit():
    Y = blob(PAD, seed=3).astype(np.float32)
    X = Y + 10.0
    a = register(X, Y, Rigid(), tol=1e-8, max_iter=80)
    b = jax.jit(lambda X, Y: register(X, Y, "rigid", tol=1e-8, max_iter=80))(X, Y)
    np.testing.assert_allclose(a.t, b.t, atol=1e-4)
    np.testing.assert_allclose(a.t, [10.0, 10.0, 10.0], atol=1e-2)
    assert a.method == "rigid" and register(X, Y, Affine(), max_iter=3).method == "affine"


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"X": np.zeros((10, 2))}, "X"),
        ({"X": np.zeros(30)}, "X"),
        ({"Y": np.zeros((0, 3))}, "Y"),
        ({"x_mask": np.ones(9, bool)}, "x_mask"),
        ({"y_mask": np.ones((10, 1), bool)}, "y_mask"),
        ({"method": "nonrigid"}, "method"),
        ({"w": 1.0}, "w"),
        ({"w": -0.1}, "w"),
        ({"sigma2": 0.0}, "sigma2"),
        ({"max_iter": -1}, "max_iter"),
        ({"block_size": 0}, "block_size"),
    ],
)
def test_misuse_raises_input_error(kwargs, field):
    args = {"X": blob(10), "Y": blob(10, seed=1)} | kwargs
    X, Y = args.pop("X"), args.pop("Y")
    with pytest.raises(InputError) as info:
        register(X, Y, **args)
    assert info.value.field == field


def _assert_identity_fallback(res, status):
    assert int(res.status) == status and not bool(res.ok) and not bool(res.converged)
    for f in ("R", "B"):
        np.testing.assert_array_equal(getattr(res, f), np.eye(3))
    np.testing.assert_array_equal(res.t, np.zeros(3))
    assert float(res.s) == 1.0 and np.isfinite(float(res.sigma2))


def test_value_problems_give_status():
    Y = blob(PAD).astype(np.float32)
    X = Y + 5.0
    Xn = X.copy()
    Xn[3, 1] = np.nan
    _assert_identity_fallback(register(Xn, Y), SolverCode.NONFINITE)
    Yi = Y.copy()
    Yi[0, 0] = np.inf
    _assert_identity_fallback(register(X, Yi, "affine"), SolverCode.NONFINITE)
    _assert_identity_fallback(register(X, Y, x_mask=np.zeros(PAD, bool)), SolverCode.DEGENERATE)
    _assert_identity_fallback(register(X, Y, y_mask=np.arange(PAD) < 2), SolverCode.DEGENERATE)
    _assert_identity_fallback(register(X, Y, "affine", y_mask=np.arange(PAD) < 3),
                              SolverCode.DEGENERATE)
    line = np.linspace(0, 1, PAD, dtype=np.float32)[:, None] * np.array([10.0, 20.0, 30.0])
    _assert_identity_fallback(register(X, line), SolverCode.DEGENERATE)
    _assert_identity_fallback(register(line, Y), SolverCode.DEGENERATE)
    plane = Y * np.array([1.0, 1.0, 0.0])
    _assert_identity_fallback(register(X, plane, "affine"), SolverCode.DEGENERATE)
    assert bool(register(plane + 3.0, plane).ok)  # a planar model is fine for rigid
    Xm = Xn.copy()
    ok = register(Xm, Y, x_mask=np.isfinite(Xm).all(1), tol=1e-8, max_iter=60)
    assert int(ok.status) == SolverCode.OK  # NaN in a masked point is ignored
    np.testing.assert_allclose(ok.t, [5.0, 5.0, 5.0], atol=1e-2)


def test_max_iter_status():
    rng = np.random.default_rng(0)
    Y = blob(100)
    X = posed(Y, Rotation.from_euler("x", 30, degrees=True).as_matrix(), 1.0, 0.0, 1.0, rng)
    res = fit(X, Y, max_iter=3, tol=1e-12)
    assert int(res.status) == SolverCode.MAX_ITER and bool(res.ok) and not bool(res.converged)
    assert int(res.n_iter) == 3
    assert SolverCode.name(res.status) == "max_iter"


# ---------------------------------------------------------------- gradients
def test_shift_of_target_shifts_t_exactly():
    rng = np.random.default_rng(21)
    Y = jnp.asarray(half_cone(12))
    X = jnp.asarray(posed(np.asarray(Y), Rotation.from_euler("y", 20, degrees=True).as_matrix(),
                          1.0, RIG_OFFSET, 2.0, rng))

    def t_of(d):
        return register(X + d, Y, max_iter=10, tol=1e-6, differentiable=True).t

    # reverse mode through the lax.scan path (forward mode: test_jvp_matches_...)
    G = jax.jacrev(t_of)(jnp.zeros(3))
    np.testing.assert_allclose(G, np.eye(3), atol=2e-4)


def test_jvp_matches_finite_differences_float64():
    rng = np.random.default_rng(22)
    with jax.enable_x64(True):
        Y = jnp.asarray(blob(60, seed=5), jnp.float64)
        X = jnp.asarray(posed(np.asarray(Y), Rotation.from_euler("z", 30, degrees=True)
                              .as_matrix(), 1.1, RIG_OFFSET, 2.0, rng), jnp.float64)
        V = jnp.asarray(rng.normal(size=X.shape), jnp.float64)

        def f(X):
            r = register(X, Y, "affine", w=0.1, max_iter=8, tol=0.0, differentiable=False)
            return jnp.concatenate([r.B.ravel(), r.t, r.sigma2[None]])

        _, jv = jax.jvp(f, (X,), (V,))  # forward mode through lax.while_loop
        eps = 1e-5
        fd = (f(X + eps * V) - f(X - eps * V)) / (2 * eps)
        np.testing.assert_allclose(jv, fd, rtol=1e-5, atol=1e-7)


def test_float32_against_float64():
    rng = np.random.default_rng(23)
    Y = half_cone(24)
    R = Rotation.from_euler("xyz", [10, -15, 20], degrees=True).as_matrix()
    X = posed(Y, R, 1.1, RIG_OFFSET, 2.0, rng)
    r32 = fit(X, Y, max_iter=30, tol=0.0)
    with jax.enable_x64(True):
        r64 = fit(jnp.asarray(X, jnp.float64), jnp.asarray(Y, jnp.float64), max_iter=30,
                       tol=0.0)
        assert r64.t.dtype == jnp.float64
        R64, s64, t64 = np.asarray(r64.R), float(r64.s), np.asarray(r64.t)
    assert r32.t.dtype == jnp.float32
    np.testing.assert_allclose(r32.R, R64, atol=2e-5)
    np.testing.assert_allclose(r32.s, s64, rtol=2e-5)
    np.testing.assert_allclose(r32.t, t64, atol=5e-3)


def test_truncated_estep_matches_dense():
    """One E-step, dense vs truncated (tiles, nearest-tile selection, dense overflow tiles), each
    under jit as ``register`` runs them (one compiled program each instead of op by op)."""
    from pepperjax.cpd import _estep, _truncated

    morton_order, tile_spheres, tiles_needed = (
        jax.jit(f) for f in (_truncated.morton_order, _truncated.tile_spheres,
                             _truncated.tiles_needed))  # fmt: skip
    estep_dense = jax.jit(_estep.estep_dense, static_argnames="block_size")
    estep_truncated = jax.jit(_truncated.estep_truncated,
                              static_argnames=("block_n", "block_m", "k_tiles", "n_overflow"))

    rng = np.random.default_rng(24)
    Y = half_cone(34)
    Y = (Y - Y.mean(0)) / 25.0
    X = Y @ Rotation.from_euler("z", 3, degrees=True).as_matrix().T + rng.normal(
        scale=0.02, size=Y.shape)
    n, tile = 1024, 64
    Xp = jnp.zeros((n, 3)).at[: len(X)].set(X)
    Yp = jnp.zeros((n, 3)).at[: len(Y)].set(Y)
    m = jnp.arange(n) < len(X)
    Xp, xm = Xp[morton_order(Xp, m)], m[morton_order(Xp, m)]
    Yp, ym = Yp[morton_order(Yp, m)], m[morton_order(Yp, m)]
    sigma2, log_c = jnp.float32(0.0005), jnp.float32(np.log(1e-3))
    cx = tile_spheres(Xp.reshape(-1, tile, 3), xm.reshape(-1, tile))
    cy = tile_spheres(Yp.reshape(-1, tile, 3), ym.reshape(-1, tile))
    d2, counts = tiles_needed(*cx, *cy, 2 * sigma2 * 16.0)
    k = int(np.sort(np.asarray(counts))[-3])  # two tiles overflow: done densely
    assert k < n // tile and int(np.sum(np.asarray(counts) > k)) <= 2  # tiles really dropped
    dense = estep_dense(Xp, xm, Yp, ym, sigma2, log_c, block_size=128)
    got = estep_truncated(Xp, xm, Yp, ym, sigma2, log_c, d2, counts, block_n=tile,
                          block_m=tile, k_tiles=k, n_overflow=2)
    # oracle: the exact E-step in float64 NumPy. At this small sigma (0.56 mm at 25 mm scale)
    # float32's |x|^2 + |y|^2 - 2 x.y loses ~1e-3 relative in P for both E-steps.
    x64, y64 = np.asarray(Xp, np.float64), np.asarray(Yp, np.float64)
    xv, yv = np.asarray(xm), np.asarray(ym)
    d2_ = ((x64[:, None, :] - y64[None, :, :]) ** 2).sum(-1)
    kern = np.exp(-d2_ / (2 * float(sigma2))) * yv[None, :]
    den = kern.sum(1) + np.exp(float(log_c))
    P = np.where(xv[:, None], kern / den[:, None], 0.0)  # (N, M)
    ref = (P.sum(0), P.sum(1), P.T @ x64,
           -np.log(den[xv]).sum() + 1.5 * xv.sum() * np.log(float(sigma2)))
    for a, b, r in zip(got, dense, ref, strict=True):
        np.testing.assert_allclose(a, r, rtol=2e-3, atol=1e-5)
        np.testing.assert_allclose(b, r, rtol=2e-3, atol=1e-5)
    with pytest.raises(InputError):
        register(X, Y, estep="fgt")
