"""The faster CPD paths against references: the frozen previous release (same fits within float32
tolerance) and exact EM (the coarse-to-fine option resumes EM exactly; its subsampled stage stays
within measured bounds). Timing lives in ``experiments/benchmark_cpd.py``, not here."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import pepperjax.cpd._baseline as baseline
from pepperjax import InputError
from pepperjax.cpd import register
from pepperjax.cpd._multires import register_coarse_to_fine


def cone_problem(n: int, seed: int, noise: float = 2.0):
    """Half truncated cone n x n grid (masked) posed ~400 mm away, with Gaussian noise."""
    y, z = np.meshgrid(np.linspace(-20.0, 20.0, n), np.linspace(0.0, 80.0, n))
    r = 15.0 + 5.0 * z / 80.0
    mask = (np.abs(y) <= r).reshape(-1)
    x = -np.sqrt(np.clip(r**2 - y**2, 0.0, None))
    Y = np.stack([x, y, z], -1).reshape(-1, 3)
    rng = np.random.default_rng(seed)
    R = Rotation.from_rotvec(rng.normal(scale=0.2, size=3)).as_matrix()
    t = np.array([400.0, 30.0, 300.0]) + rng.normal(scale=5.0, size=3)
    X = 1.05 * Y @ R.T + t + rng.normal(scale=noise, size=Y.shape)
    return X.astype(np.float32), Y.astype(np.float32), mask


def _close(a, b, atol_B=2e-5, atol_t=2e-3, rtol_s2=1e-4):
    np.testing.assert_allclose(np.asarray(a.B), np.asarray(b.B), atol=atol_B)
    np.testing.assert_allclose(np.asarray(a.t), np.asarray(b.t), atol=atol_t)
    np.testing.assert_allclose(float(a.sigma2), float(b.sigma2), rtol=rtol_s2)
    assert int(a.n_iter) == int(b.n_iter)


@pytest.mark.parametrize(("method", "w", "estep"), [("rigid", 0.0, "dense"),
                                                    ("affine", 0.1, "truncated")])
def test_same_fit_as_frozen_baseline(method, w, estep):
    X, Y, mask = cone_problem(36, seed=3)
    kw = dict(w=w, max_iter=30, tol=0.0, x_mask=mask, y_mask=mask, estep=estep,
              differentiable=False)
    _close(register(X, Y, method, **kw), baseline.register(X, Y, method, **kw))


def test_one_program_for_every_valid_count():
    """The while loop's dense E-step stops after the last valid target point: targets of one
    length with valid counts two 256-buckets apart run one compiled program (the first call is
    the test above's), and each fit is the frozen release's (a program per bucket) within float32
    tolerance."""
    from pepperjax.cpd._register import _register_jit

    X, Y, mask = cone_problem(36, seed=3)
    kw = dict(w=0.0, max_iter=30, tol=0.0, y_mask=mask, estep="dense", differentiable=False)
    new_programs = []
    for keep in (1.0, 0.6):
        xm = mask & (np.random.default_rng(0).random(mask.shape) < keep)
        before = _register_jit._cached._cache_size()
        ours = register(X, Y, "rigid", x_mask=xm, **kw)
        new_programs.append(_register_jit._cached._cache_size() - before)
        _close(ours, baseline.register(X, Y, "rigid", x_mask=xm, **kw))
    assert new_programs[1] == 0


def test_estep_skipped_trailing_blocks_bit_for_bit():
    """``n_blocks``: the blocks after it are all masked, and skipping them changes no bit."""
    import functools

    import jax.numpy as jnp

    from pepperjax.cpd._estep import estep_dense

    rng = np.random.default_rng(5)
    X = rng.normal(size=(700, 3)).astype(np.float32)
    Y = (X[:200] + rng.normal(scale=0.1, size=(200, 3))).astype(np.float32)
    xm = np.arange(700) < 300
    xm[:300] &= rng.random(300) > 0.1
    f = jax.jit(functools.partial(estep_dense, block_size=128))
    args = (jnp.asarray(X), jnp.asarray(xm), jnp.asarray(Y), jnp.ones(200, bool),
            jnp.float32(0.05), jnp.float32(-np.inf))
    for a, b in zip(f(*args), f(*args, n_blocks=jnp.int32(3)), strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize(("method", "w"), [("rigid", 0.1), ("affine", 0.0)])
def test_coarse_to_fine_stride_1_resumes_exact_em(method, w):
    """stride 1: two calls (15 + 15 iterations) give the 30 iterations of one exact call (on the
    30 x 30 grid of the subsampled test below: the rigid case shares its compiled programs)."""
    X, Y, mask = cone_problem(30, seed=1)
    kw = dict(w=w, max_iter=30, tol=0.0, x_mask=mask, y_mask=mask)
    ours = register_coarse_to_fine(X, Y, method, stride=1, coarse_iter=15, **kw)
    _close(ours, register(X, Y, method, **kw), atol_B=1e-4, atol_t=5e-3, rtol_s2=5e-4)


def test_coarse_to_fine_float64_resume_is_exact():
    with jax.enable_x64(True):
        X, Y, mask = cone_problem(20, seed=2)
        X, Y = X.astype(np.float64), Y.astype(np.float64)
        kw = dict(w=0.1, max_iter=20, tol=0.0, x_mask=mask, y_mask=mask)
        ours = register_coarse_to_fine(X, Y, "rigid", stride=1, coarse_iter=7, **kw)
        ref = register(X, Y, "rigid", **kw)
        np.testing.assert_allclose(np.asarray(ours.B), np.asarray(ref.B), atol=1e-11)
        np.testing.assert_allclose(np.asarray(ours.t), np.asarray(ref.t), atol=1e-9)


def test_coarse_to_fine_subsampled_near_exact_em():
    """stride 2, 15 coarse iterations on a 30 x 30 grid: seeds 0-5 differed from exact EM by at
    most 0.36 deg, 0.14 mm, 1.1e-3 in scale (the weak rotation about the cone's axis, not
    converged in 30 iterations); bounds about twice that, checked on other seeds."""
    for seed in (6, 7):
        X, Y, mask = cone_problem(30, seed=seed)
        kw = dict(w=0.1, max_iter=30, tol=0.0, x_mask=mask, y_mask=mask)
        ours = register_coarse_to_fine(X, Y, "rigid", stride=2, coarse_iter=15, **kw)
        ref = register(X, Y, "rigid", **kw)
        assert int(ours.n_iter) == 30 and bool(ours.ok)
        dR = Rotation.from_matrix(np.asarray(ours.R) @ np.asarray(ref.R).T).magnitude()
        assert np.degrees(dR) < 0.75
        assert np.max(np.abs(np.asarray(ours.t) - np.asarray(ref.t))) < 0.3
        assert abs(float(ours.s) / float(ref.s) - 1) < 2.5e-3


def test_coarse_to_fine_bad_options():
    X, Y, _ = cone_problem(10, seed=0)
    with pytest.raises(InputError, match="stride"):
        register_coarse_to_fine(X, Y, stride=0)
    with pytest.raises(InputError, match="coarse_iter"):
        register_coarse_to_fine(X, Y, coarse_iter=-1)


@pytest.mark.parametrize("w_log_c", [None, np.log(1e-2)])
@pytest.mark.parametrize("block", [128, 1024])
def test_estep_layout_against_float64_oracle(w_log_c, block):
    """The structure-of-arrays E-step (eq. 6-7 of Myronenko & Song) against the exact E-step in
    float64 NumPy: ragged N (not a multiple of the block), masked points on both sides, w = 0
    (the max shift) and w > 0, one block and many."""
    import jax.numpy as jnp

    from pepperjax.cpd._estep import auto_block_size, estep_dense

    rng = np.random.default_rng(3)
    n, m = 333, 290
    X = rng.normal(size=(n, 3)).astype(np.float32)
    Y = (X[:m] + rng.normal(scale=0.1, size=(m, 3))).astype(np.float32)
    xm = rng.random(n) > 0.1
    ym = rng.random(m) > 0.1
    X[~xm] = 1e3  # masked points never count, whatever their coordinates
    sigma2 = np.float32(0.05)
    log_c = -np.inf if w_log_c is None else w_log_c
    got = estep_dense(jnp.asarray(X), jnp.asarray(xm), jnp.asarray(Y), jnp.asarray(ym),
                      jnp.float32(sigma2), jnp.float32(log_c), block_size=block)
    x64, y64 = X.astype(np.float64), Y.astype(np.float64)
    kern = np.exp(-((x64[:, None] - y64[None]) ** 2).sum(-1) / (2 * float(sigma2))) * ym
    den = np.where(xm, kern.sum(1) + np.exp(log_c), 1.0)  # masked rows: no 0 / 0
    P = np.where(xm[:, None], kern / den[:, None], 0.0)
    ref = (P.sum(0), P.sum(1), P.T @ x64,
           -np.log(den[xm]).sum() + 1.5 * xm.sum() * np.log(float(sigma2)))
    for a, r in zip(got, ref, strict=True):
        np.testing.assert_allclose(np.asarray(a), r, rtol=1e-4, atol=1e-5)
    assert auto_block_size(n, m) == 128 and auto_block_size(20, 10**5) == 32
