"""Ray casting against analytic shapes; SDF precision at hits; kinds and indices."""

from __future__ import annotations

import numpy as np
import pytest

from pepperjax import InputError
from pepperjax.sim.fruits import Fruit, lab_set
from pepperjax.sim.world import Capsule, Leaf, Scene

R_SPHERE, C_SPHERE = 25.0, np.array([300.0, 20.0, 0.0])
AX = np.array([20.0, 30.0, 25.0])  # ellipsoid semi-axes (x, y, z)


def _rays_towards(centre, spread, n, seed):
    rng = np.random.default_rng(seed)
    target = centre + rng.uniform(-spread, spread, (n, 3))
    o = np.zeros((n, 3))
    d = target / np.linalg.norm(target, axis=1, keepdims=True)
    return o, d


def _ray_ellipsoid(o, d, c, ax):
    oo, dd = (o - c) / ax, d / ax
    a = (dd * dd).sum(1)
    b = (oo * dd).sum(1)
    cc = (oo * oo).sum(1) - 1
    disc = b * b - a * cc
    t = (-b - np.sqrt(np.maximum(disc, 0))) / a
    return np.where(disc > 0, t, np.inf), disc / a


@pytest.fixture(scope="module")
def analytic_scene():
    sphere = Fruit(length=2 * R_SPHERE, r_tip=R_SPHERE, r_top=R_SPHERE, top_flat=0.0)
    sphere = sphere.with_pose(np.eye(3), C_SPHERE - [0, 0, R_SPHERE])
    # an ellipsoid: the sphere base scaled in x and y (Fruit.sx, sy), z semi-axis = radius
    ell = Fruit(length=2 * AX[2], r_tip=AX[2], r_top=AX[2], top_flat=0.0, sx=AX[0] / AX[2],
                sy=AX[1] / AX[2])  # fmt: skip
    ell = ell.with_pose(np.eye(3), np.array([300.0, -80.0, -AX[2]]))
    disc = Leaf(
        np.array([350.0, 0.0, 120.0]), np.eye(3)[:, [1, 2, 0]], 40.0, 40.0, half_thickness=0.5
    )  # fmt: skip  (normal = x_M)
    # plus a fruit and two stems far out of sight: the layout of the cluttered scene below (3
    # fruits, 1 leaf, 3 stems), so that both compile one ray caster
    far = sphere.with_pose(np.eye(3), np.array([0.0, 0.0, -1.0e6]))
    caps = [Capsule([400, 0, -150], [400, 0, -100], 5.0)]
    caps += [Capsule([0, 0, -1.0e6 - 10 * i], [0, 0, -1.0e6 - 10 * i - 40], 4.0) for i in (1, 2)]
    return Scene.build([sphere, ell, far], [disc], caps, peduncles=False)


def test_sphere_hits_distances_and_normals(analytic_scene):
    o, d = _rays_towards(C_SPHERE, 35.0, 3000, 0)
    h = analytic_scene.raycast(o, d)
    t_true, disc = _ray_ellipsoid(o, d, C_SPHERE, np.full(3, R_SPHERE))
    clear = np.abs(disc) > 0.01  # away from the silhouette (disc = cos^2 of the incidence)
    hit = np.asarray(h.hit)
    assert np.array_equal(hit[clear], np.isfinite(t_true)[clear])
    both = hit & np.isfinite(t_true) & (disc > 0.01)  # cos(incidence) > 0.1
    assert both.sum() > 1000
    np.testing.assert_allclose(np.asarray(h.t)[both], t_true[both], atol=0.05)
    p = o[both] + np.asarray(h.t)[both, None] * d[both]
    n_true = (p - C_SPHERE) / R_SPHERE
    assert np.all(np.sum(np.asarray(h.normal)[both] * n_true, axis=1) > 0.999)
    assert np.all(np.asarray(h.kind)[both] == 1) and np.all(np.asarray(h.index)[both] == 0)


def test_ellipsoid_hit_distances(analytic_scene):
    c = np.array([300.0, -80.0, 0.0])
    o, d = _rays_towards(c, 35.0, 2000, 1)
    h = analytic_scene.raycast(o, d)
    t_true, disc = _ray_ellipsoid(o, d, c, AX)
    ok = np.asarray(h.hit) & np.isfinite(t_true) & (disc > 0.01)  # cos(incidence) > 0.1
    assert ok.sum() > 500
    np.testing.assert_allclose(np.asarray(h.t)[ok], t_true[ok], atol=0.05)
    assert np.all(np.asarray(h.index)[ok] == 1)


def test_disc_sdf_is_exact_and_face_hits(analytic_scene):
    disc = Leaf(np.zeros(3), np.eye(3), 40.0, 40.0, half_thickness=0.5)
    rng = np.random.default_rng(2)
    p = rng.uniform(-60, 60, (3000, 3)) * [1, 1, 0.3]
    rho, z = np.hypot(p[:, 0], p[:, 1]), np.abs(p[:, 2])
    dr, dz = rho - 40.0, z - 0.5
    outside = np.hypot(np.maximum(dr, 0), np.maximum(dz, 0))
    inside = -np.minimum(-dr, -dz)  # distance to the nearest face, negative inside
    want = np.where((dr > 0) | (dz > 0), outside, np.maximum(dr, dz))
    del inside
    got = np.asarray(Scene.build(leaves=[disc]).sdf(p))
    np.testing.assert_allclose(got, want, atol=1e-3)
    # rays along +x onto the face at x = 350 - 0.5
    n = 600  # > one chunk: the same compiled program as the other tests
    yz = rng.uniform(-25, 25, (n, 2))  # inside the disc's radius 40
    o = np.column_stack([np.zeros(n), yz[:, 0], 120 + yz[:, 1]])
    h = analytic_scene.raycast(o, np.tile([1.0, 0, 0], (n, 1)))
    assert np.all(np.asarray(h.kind) == 2)
    np.testing.assert_allclose(np.asarray(h.t), 349.5, atol=0.05)
    np.testing.assert_allclose(np.asarray(h.normal), np.tile([-1.0, 0, 0], (n, 1)), atol=1e-3)


def test_capsule_sdf_matches_sampled_segment():
    cap = Capsule([0, 0, 0], [30, 40, 0], 5.0)
    rng = np.random.default_rng(3)
    p = rng.uniform(-30, 60, (500, 3))
    seg = np.linspace(0, 1, 20001)[:, None] * np.array([30.0, 40.0, 0.0])
    want = np.array([np.min(np.linalg.norm(seg - q, axis=1)) for q in p]) - 5.0
    got = np.asarray(Scene.build(stems=[cap]).sdf(p))
    np.testing.assert_allclose(got, want, atol=0.01)


def test_hits_are_on_the_surface_in_a_cluttered_scene():
    fr = [f.with_pose(np.eye(3), [380.0 + 30 * i, -60.0 + 60 * i, -40.0]) for i, f in
          enumerate(lab_set()[:3])]  # fmt: skip
    lv = [Leaf([340, 30, 20], np.eye(3)[:, [1, 2, 0]], 50, 25, cu=0.01, cv=-0.02)]
    scene = Scene.build(fr, lv)
    o, d = _rays_towards(np.array([400.0, 0, 0]), 110.0, 4000, 4)
    h = scene.raycast(o, d)
    hit = np.asarray(h.hit)
    assert hit.mean() > 0.2
    p = o[hit] + np.asarray(h.t)[hit, None] * d[hit]
    assert np.abs(np.asarray(scene.sdf(p))).max() < 0.05
    kinds = set(np.asarray(h.kind)[hit].tolist())
    assert {1, 2, 3} <= kinds
    assert set(np.asarray(h.index)[np.asarray(h.kind) == 1].tolist()) == {0, 1, 2}
    miss = ~hit
    assert np.all(np.isinf(np.asarray(h.t)[miss])) and np.all(np.asarray(h.index)[miss] == -1)
    assert np.all(np.asarray(h.kind)[miss] == 0) and np.all(np.asarray(h.normal)[miss] == 0)
    # max_dist_mm cuts hits off
    h2 = scene.raycast(o, d, max_dist_mm=300.0)
    assert not np.any(np.asarray(h2.hit))


def test_only_hides_objects_and_keeps_shapes(analytic_scene):
    sub = analytic_scene.only(fruits=[1])
    assert sub.n_fruits == 3 and sub.n_leaves == 1 and sub.n_stems == 3
    o, d = _rays_towards(C_SPHERE, 10.0, 600, 5)
    assert not np.any(np.asarray(sub.raycast(o, d).hit))
    assert np.all(np.asarray(analytic_scene.raycast(o, d).hit))


def test_bad_rays_raise(analytic_scene):
    with pytest.raises(InputError, match="origins"):
        analytic_scene.raycast(np.zeros((3, 2)), np.zeros((3, 2)))
    with pytest.raises(InputError, match="dirs"):
        analytic_scene.raycast(np.zeros((3, 3)), np.zeros((4, 3)))
