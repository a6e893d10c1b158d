import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays
from scipy.cluster.vq import kmeans2

from shared.cloud.boxes import (
    OrientedBox,
    fit_boxes,
    minimum_volume_box,
    principal_axes_box,
    regression_plane_box,
)
from shared.plant.generator import generate

BUILDERS = {"pca": principal_axes_box, "regression": regression_plane_box, "jitter": minimum_volume_box}


def random_rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def anisotropic_cloud(seed: int, n: int = 400) -> np.ndarray:
    rng = np.random.default_rng(seed)
    scale = rng.uniform(0.05, 3.0, size=3)
    pts = rng.normal(size=(n, 3)) * scale if seed % 2 else rng.uniform(-1, 1, size=(n, 3)) * scale
    return pts @ random_rotation(rng).T + rng.uniform(-10, 10, size=3)


def box_surface_cloud(seed: int, extents=(4.0, 2.0, 1.0), n_surface=600, n_corner=3000):
    """Points on the surface of a randomly rotated box (its 8 corners included, so the
    true minimum volume is prod(extents)), plus a heavy blob near one corner that
    tilts the principal axes."""
    rng = np.random.default_rng(seed)
    h = np.asarray(extents) / 2
    p = rng.uniform(-1, 1, size=(n_surface, 3))
    face = rng.integers(0, 3, size=n_surface)
    p[np.arange(n_surface), face] = np.sign(p[np.arange(n_surface), face])
    corners = ((np.arange(8)[:, None] >> np.arange(3)) & 1) * 2.0 - 1.0
    blob = np.clip(np.array([0.8, 0.8, 0.8]) + 0.15 * rng.normal(size=(n_corner, 3)), -1, 1)
    local = np.vstack([p, corners, blob]) * h
    return local @ random_rotation(rng).T + rng.uniform(-5, 5, size=3), float(np.prod(extents))


@pytest.fixture(scope="module")
def real_clusters():
    """Vertex clusters of a generated hazel (k-means on positions)."""
    m = generate("hazel", seed=3)
    p = m.positions.astype(np.float64)
    _, lab = kmeans2(p, 48, seed=1, minit="points")
    lab = np.unique(lab, return_inverse=True)[1]
    return p, lab


def check_frame(box: OrientedBox) -> None:
    a = box.axes
    np.testing.assert_allclose(a @ a.T, np.eye(3), atol=1e-9)
    np.testing.assert_allclose(np.cross(a[0], a[1]), a[2], atol=1e-9)
    assert np.linalg.det(a) > 0
    h = box.half_extents
    assert h[0] >= h[1] >= h[2] >= 0


# ---- containment and frames ---------------------------------------------------------
@pytest.mark.parametrize("method", list(BUILDERS))
@pytest.mark.parametrize("seed", range(8))
def test_boxes_contain_random_clouds(method, seed):
    pts = anisotropic_cloud(seed)
    box = BUILDERS[method](pts)
    assert box.contains(pts, tol=1e-9).all()
    check_frame(box)
    # tight: every face touches the cloud
    q = box.to_local(pts)
    np.testing.assert_allclose(q.max(axis=0), box.half_extents, atol=1e-9)
    np.testing.assert_allclose(-q.min(axis=0), box.half_extents, atol=1e-9)


@pytest.mark.parametrize("method", list(BUILDERS))
def test_boxes_contain_real_clusters(method, real_clusters):
    p, lab = real_clusters
    boxes = fit_boxes(p, lab, method=method)
    for k, box in enumerate(boxes):
        pts = p[lab == k]
        assert box.contains(pts, tol=1e-9).all(), k
        check_frame(box)
        single = BUILDERS[method](pts)
        assert single.contains(pts, tol=1e-9).all(), k
        np.testing.assert_allclose(single.volume, box.volume, rtol=1e-6, atol=1e-15)


def test_contains_tolerance_and_outside_points():
    box = OrientedBox.from_frame([1.0, 2.0, 3.0], np.eye(3), [2.0, 1.0, 0.5])
    inside = np.array([[1.0, 2.0, 3.0], [3.0, 3.0, 3.5]])
    outside = np.array([[3.1, 2.0, 3.0], [1.0, 2.0, 3.6], [1.0, 0.9, 3.0]])
    assert box.contains(inside).all()
    assert not box.contains(outside).any()
    assert box.contains(np.array([[3.05, 2.0, 3.0]]), tol=0.1).all()
    assert box.contains(box.corners()).all()


def test_box_geometry():
    rng = np.random.default_rng(5)
    r = random_rotation(rng)
    box = OrientedBox.from_frame([1.0, -2.0, 0.5], r, [0.5, 3.0, 1.0])   # unsorted on purpose
    check_frame(box)
    np.testing.assert_allclose(box.half_extents, [3.0, 1.0, 0.5])
    np.testing.assert_allclose(box.axes[0], r[1])
    np.testing.assert_allclose(np.abs(box.axes[2]), np.abs(r[0]))
    assert box.volume == pytest.approx(6.0 * 2.0 * 1.0)
    np.testing.assert_allclose(box.extents, [6.0, 2.0, 1.0])
    c = box.corners()
    assert c.shape == (8, 3)
    np.testing.assert_allclose(np.abs(box.to_local(c)), np.broadcast_to(box.half_extents, (8, 3)), atol=1e-12)
    np.testing.assert_allclose(c.mean(axis=0), box.center, atol=1e-12)
    np.testing.assert_allclose(box.to_world(box.to_local(c)), c, atol=1e-12)
    again = minimum_volume_box(c)
    assert again.volume == pytest.approx(box.volume, rel=1e-6)
    with pytest.raises(Exception):
        box.center = np.zeros(3)           # frozen
    with pytest.raises(ValueError):
        box.center[0] = 1.0                # read-only array


# ---- the jitter ---------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(40))
def test_jitter_never_larger_than_pca(seed):
    rng = np.random.default_rng(1000 + seed)
    n = int(rng.choice([1, 2, 3, 4, 5, 8, 30, 300]))
    pts = anisotropic_cloud(seed, n=n)
    pca = principal_axes_box(pts)
    jit = minimum_volume_box(pts)
    scale = pca.extents[0] ** 3
    assert jit.volume <= pca.volume * (1 + 1e-12) + 1e-12 * scale
    assert jit.contains(pts, tol=1e-9).all()
    check_frame(jit)


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, st.tuples(st.integers(1, 40), st.just(3)),
              elements=st.floats(-100, 100, allow_nan=False, allow_infinity=False)))
def test_jitter_never_larger_than_pca_hypothesis(pts):
    pca = principal_axes_box(pts)
    jit = minimum_volume_box(pts)
    scale = max(pca.extents[0], 1e-300) ** 3
    assert jit.volume <= pca.volume * (1 + 1e-12) + 1e-12 * scale
    assert jit.contains(pts, tol=1e-9 * (1 + np.abs(pts).max())).all()
    check_frame(jit)


@pytest.mark.parametrize("seed", range(6))
def test_jitter_recovers_rotated_box_where_pca_fails(seed):
    pts, true_volume = box_surface_cloud(seed)
    pca = principal_axes_box(pts)
    jit, info = minimum_volume_box(pts, return_info=True)
    assert jit.volume >= true_volume * (1 - 1e-9)      # nothing beats the true box
    assert jit.volume <= true_volume * 1.02
    assert pca.volume > true_volume * 1.05, "the corner blob should mislead PCA"
    np.testing.assert_allclose(jit.extents, [4.0, 2.0, 1.0], rtol=0.02)
    assert info["final_step_deg"] <= 1.0
    assert info["start_volume"] == pytest.approx(pca.volume, rel=1e-9)


def test_single_start_one_degree_schedule_still_improves():
    """The paper's setting: one start, one-degree steps (no coarse phase)."""
    pts, true_volume = box_surface_cloud(11)
    pca = principal_axes_box(pts)
    jit, info = minimum_volume_box(pts, step_deg=1.0, min_step_deg=1.0, n_starts=1, return_info=True)
    assert jit.volume < pca.volume
    assert info["final_step_deg"] == 1.0


def test_regression_box_between_pca_and_jitter():
    for seed in range(6):
        pts, _ = box_surface_cloud(seed)
        pca, reg, jit = (f(pts) for f in BUILDERS.values())
        assert reg.volume <= pca.volume * (1 + 1e-9)
        assert jit.volume <= reg.volume * (1 + 1e-9)


def test_flat_cloud_gets_tight_rectangle():
    """Exactly coplanar points: volume is 0 for every in-plane rotation, so the area decides."""
    rng = np.random.default_rng(2)
    local = rng.uniform(-1, 1, size=(500, 2)) * [2.0, 0.5]
    blob = np.clip(rng.normal([1.8, 0.4], 0.05, size=(2000, 2)), [-2.0, -0.5], [2.0, 0.5])
    local = np.vstack([local, blob, [[2, 0.5], [-2, -0.5], [2, -0.5], [-2, 0.5]]])
    for rotate in (False, True):
        p = np.c_[local, np.zeros(len(local))]
        if rotate:
            p = p @ random_rotation(rng).T
        pca = principal_axes_box(p)
        jit = minimum_volume_box(p)
        assert jit.contains(p, tol=1e-9).all()
        np.testing.assert_allclose(jit.extents[:2], [4.0, 1.0], rtol=1e-6)
        assert jit.extents[2] < 1e-9
        assert pca.extents[0] * pca.extents[1] > 1.05 * 4.0, "PCA rectangle should be worse"
        assert jit.flatness < 1e-6


def test_degenerate_inputs():
    one = minimum_volume_box([[1.0, 2.0, 3.0]])
    np.testing.assert_allclose(one.center, [1, 2, 3])
    assert one.volume == 0 and one.flatness == 0.0
    line = np.outer(np.linspace(0, 1, 20), [1.0, 2.0, 2.0])
    for f in BUILDERS.values():
        b = f(line)
        assert b.extents[0] == pytest.approx(3.0)
        assert b.extents[1] < 1e-9
        assert b.contains(line, tol=1e-9).all()
        check_frame(b)
    dup = np.repeat([[0.0, 0, 0], [1, 1, 1], [1, 0, 0], [0, 1, 0], [0, 0, 1]], 10, axis=0)
    assert minimum_volume_box(dup).contains(dup, tol=1e-9).all()


# ---- flatness --------------------------------------------------------------------
@pytest.mark.parametrize("method", list(BUILDERS))
def test_flatness(method):
    rng = np.random.default_rng(9)
    r = random_rotation(rng)
    flat = (rng.uniform(-1, 1, size=(800, 3)) * [2.0, 1.5, 0.05]) @ r.T
    cube = (rng.uniform(-1, 1, size=(800, 3)) * [1.0, 0.9, 0.8]) @ r.T
    assert BUILDERS[method](flat).flatness < 0.1
    assert BUILDERS[method](cube).flatness > 0.5


# ---- fit_boxes -------------------------------------------------------------------
def test_fit_boxes_one_per_label(real_clusters):
    p, lab = real_clusters
    k = lab.max() + 1
    for method in ("jitter", "pca", "regression"):
        boxes = fit_boxes(p, lab, method=method)
        assert len(boxes) == k
        assert all(isinstance(b, OrientedBox) for b in boxes)
    # labels need not be sorted; each box bounds exactly its own cluster
    rng = np.random.default_rng(0)
    perm = rng.permutation(len(p))
    boxes = fit_boxes(p[perm], lab[perm])
    for j, b in enumerate(boxes):
        own = p[lab == j]
        assert b.contains(own, tol=1e-9).all()
        np.testing.assert_allclose(b.center, minimum_volume_box(own).center, atol=1e-6)


def test_fit_boxes_vs_trimesh_on_real_clusters(real_clusters):
    """Regression guard for the benchmark's claim: as small as trimesh's boxes or smaller."""
    trimesh = pytest.importorskip("trimesh")
    p, lab = real_clusters
    boxes = fit_boxes(p, lab)
    ratio = np.array([b.volume / np.prod(trimesh.bounds.oriented_bounds(p[lab == j])[1])
                      for j, b in enumerate(boxes)])
    assert np.median(ratio) <= 1.0
    assert np.mean(ratio <= 1.05) >= 0.95


# ---- bad input -------------------------------------------------------------------
@pytest.mark.parametrize("f", [principal_axes_box, regression_plane_box, minimum_volume_box])
def test_bad_points_raise(f):
    with pytest.raises(ValueError, match="nan"):
        f([[0.0, 0, 0], [1, np.nan, 0]])
    with pytest.raises(ValueError, match=r"points\[0, 2\] is inf"):
        f([[0.0, 0, np.inf]])
    with pytest.raises(ValueError, match=r"shape \(N, 3\), got shape \(5, 2\)"):
        f(np.zeros((5, 2)))
    with pytest.raises(ValueError, match=r"got shape \(3,\)"):
        f(np.zeros(3))
    with pytest.raises(ValueError, match="at least 1 point, got 0"):
        f(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="points must be"):
        f([[1, 2, 3], [4, 5]])


def test_bad_options_and_labels_raise():
    p = np.random.default_rng(0).normal(size=(10, 3))
    with pytest.raises(ValueError, match="step_deg"):
        minimum_volume_box(p, step_deg=0)
    with pytest.raises(ValueError, match="min_step_deg"):
        minimum_volume_box(p, step_deg=1, min_step_deg=2)
    with pytest.raises(ValueError, match="n_starts"):
        minimum_volume_box(p, n_starts=9)
    with pytest.raises(ValueError, match="method"):
        fit_boxes(p, np.zeros(10, int), method="exact")
    with pytest.raises(ValueError, match=r"labels must have shape \(10,\), got shape \(9,\)"):
        fit_boxes(p, np.zeros(9, int))
    with pytest.raises(ValueError, match="label 1 has no points"):
        fit_boxes(p, np.r_[np.zeros(5, int), np.full(5, 2)])
    with pytest.raises(ValueError, match="-1"):
        fit_boxes(p, np.r_[np.zeros(9, int), -1])
    with pytest.raises(ValueError, match="integers"):
        fit_boxes(p, np.full(10, 0.5))
    with pytest.raises(ValueError, match="nan"):
        fit_boxes(np.r_[p[:9], [[np.nan, 0, 0]]], np.zeros(10, int))
    with pytest.raises(ValueError, match="unknown jitter options"):
        fit_boxes(p, np.zeros(10, int), step=3)


def test_box_constructor_checks():
    with pytest.raises(ValueError, match="orthonormal"):
        OrientedBox(np.zeros(3), np.diag([1.0, 2.0, 1.0]), [3, 2, 1])
    with pytest.raises(ValueError, match="right-handed"):
        OrientedBox(np.zeros(3), np.diag([1.0, 1.0, -1.0]), [3, 2, 1])
    with pytest.raises(ValueError, match="sorted"):
        OrientedBox(np.zeros(3), np.eye(3), [1, 2, 3])
    with pytest.raises(ValueError, match=r"center must have shape \(3,\), got shape \(2,\)"):
        OrientedBox(np.zeros(2), np.eye(3), [3, 2, 1])
    with pytest.raises(ValueError, match="half_extents must be finite"):
        OrientedBox(np.zeros(3), np.eye(3), [np.nan, 2, 1])
