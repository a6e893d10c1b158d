import numpy as np
import pytest

from shared.cloud.billboards import slab_billboards, trunk_triangles
from shared.cloud.planes import assign_planes, triangles_of
from shared.cloud.slabs import FAMILIES, allocate_slabs, family_directions, group_medians, slab_depths, slab_fit
from shared.plant.generator import generate

from tests.shared.cloud.test_planes import leaves


def test_slab_depths_find_the_clumps_and_planes_go_where_they_save_most():
    x = np.r_[np.full(10, -2.0), np.full(10, 0.0), np.full(10, 3.0)]
    w = np.ones(30)
    depths, cost = slab_depths(x, w, 3)
    assert depths.tolist() == [-2.0, 0.0, 3.0] and cost == 0.0
    one, cost1 = slab_depths(x, w, 1)
    assert one.tolist() == [0.0] and cost1 == pytest.approx(50.0)
    # a spread family (three clumps) and a flat one (one depth): the flat one keeps one plane
    flat = np.zeros(30)
    per = allocate_slabs([x, flat], [w, w], 4)
    assert [len(p) for p in per] == [3, 1]
    # an empty family gets nothing, and a budget below the families is respected
    per = allocate_slabs([x, np.zeros(0), flat], [w, np.zeros(0), w], 1)
    assert [len(p) for p in per] == [1, 0, 0]
    with pytest.raises(ValueError, match="n >= 1"):
        slab_depths(x, w, 0)


def test_fewer_planes_than_families_go_to_the_heaviest():
    x = np.linspace(0, 1, 10)
    per = allocate_slabs([x, x, x], [np.full(10, 0.01), np.full(10, 0.02), np.full(10, 300.0)], 2)
    assert [len(p) for p in per] == [0, 1, 1]


def test_a_heavy_depth_does_not_take_several_planes():
    # most of the weight on one depth: two planes still reach the light depths beside it
    x = np.array([0.0, 0.0, 0.0, 1.0, 2.0, 3.0])
    w = np.array([10.0, 10.0, 10.0, 1.0, 1.0, 1.0])
    costs = [slab_depths(x, w, n)[1] for n in (1, 2, 3, 4)]
    assert costs[1] == pytest.approx(2.0) and costs[2] == pytest.approx(1.0) and costs[3] == 0.0
    assert all(a > b for a, b in zip(costs, costs[1:])), "each plane more lowers the error"
    per = allocate_slabs([x], [w], 4)
    assert len(per[0]) == 4 and len(np.unique(per[0])) == 4


def test_group_medians_match_a_sort_per_group():
    rng = np.random.default_rng(3)
    v, w, g = rng.normal(size=500), rng.random(500), rng.integers(0, 6, 500)
    g[g == 4] = 5  # an empty group
    med = group_medians(v, w, g, 6)
    assert np.isnan(med[4])
    for k in (0, 1, 2, 3, 5):
        s = g == k
        o = np.argsort(v[s])
        c = np.cumsum(w[s][o])
        assert med[k] == v[s][o][np.searchsorted(c, 0.5 * c[-1])]


def test_leaves_go_to_the_family_they_face_at_their_own_depth():
    # Two layers of up-facing leaves and one wall of side-facing ones.
    rng = np.random.default_rng(0)
    up = [[0, 1, 0]] * 20 + [[1, 0, 0]] * 10
    centres = np.vstack([np.c_[rng.uniform(-1, 1, 10), np.zeros(10), rng.uniform(-1, 1, 10)],
                         np.c_[rng.uniform(-1, 1, 10), np.ones(10), rng.uniform(-1, 1, 10)],
                         np.c_[np.full(10, 0.5), rng.uniform(0, 1, 10), rng.uniform(-1, 1, 10)]])
    tris = triangles_of(leaves(up, centres, size=0.05), np.arange(30))
    fit = slab_fit(tris, family_directions("axes"), 3)
    assert fit.n_planes == 3
    n = np.abs(fit.normals[fit.owner])
    assert np.allclose(n[:20], [0, 1, 0]) and np.allclose(n[20:], [1, 0, 0])
    # the two horizontal layers each on its own plane, at its own height
    assert len(set(fit.owner[:10])) == 1 and len(set(fit.owner[10:20])) == 1
    assert fit.owner[0] != fit.owner[10]
    depth = np.abs(tris.centroid @ fit.normals.T - fit.offsets)[np.arange(30), fit.owner]
    assert depth.max() < 0.05


def test_slab_fit_puts_each_triangle_on_one_plane_of_the_offered_orientations():
    m = generate("hazel", seed=1, detail=0.5)
    v = m.positions[m.triangles].astype(np.float64)
    tris = triangles_of(v, np.arange(m.n_triangles))
    d = family_directions("axes_diagonals")
    fit = slab_fit(tris, d, 20)
    assert fit.n_planes <= 20 and len(fit.owner) == m.n_triangles
    assert set(np.unique(fit.owner)) == set(range(fit.n_planes)), "no empty plane is kept"
    # normals never leave the families
    assert np.all(np.abs(fit.normals @ d.T).max(axis=1) > 1 - 1e-9)
    # never worse than the planes where they started, and the same every time
    start = slab_fit(tris, d, 20, iterations=0)
    assert fit.error <= start.error + 1e-9
    again = slab_fit(tris, d, 20)
    assert np.array_equal(again.owner, fit.owner) and np.array_equal(again.offsets, fit.offsets)
    # each triangle is on its least-error plane
    check = assign_planes(tris, fit.normals, fit.offsets)
    assert np.array_equal(check.owner, fit.owner)


def test_slab_fit_refuses_bad_input():
    tris = triangles_of(leaves([[0, 1, 0]], np.zeros((1, 3))), np.zeros(1, int))
    with pytest.raises(ValueError, match="directions"):
        slab_fit(tris, np.zeros((0, 3)), 3)
    with pytest.raises(ValueError, match="n_planes"):
        slab_fit(tris, np.eye(3), 0)
    with pytest.raises(ValueError, match="slab family set 'nope'"):
        family_directions("nope")
    assert set(FAMILIES) >= {"axes", "axes_diagonals"}


def test_slab_billboards_bake_every_triangle_once_within_the_budget():
    m = generate("birch", seed=2, detail=0.5)
    plans, info = slab_billboards(m, 32, "axes_diagonals", trunk_pair_from=32)
    assert len(plans) <= 32 and info["trunk_pair"] and info["slabs"] == "axes_diagonals"
    trunk = set(trunk_triangles(m).tolist())
    layers = np.concatenate([p.triangles for p in plans[:-2]])
    assert len(layers) == len(set(layers.tolist())), "a triangle on two layers"
    assert set(layers.tolist()) | trunk == set(range(m.n_triangles)) and not trunk & set(layers.tolist())
    # both trunk quads hold the trunk's triangles
    assert all(set(p.triangles.tolist()) == trunk for p in plans[-2:])


def test_plant_triangles_are_shared_read_only_and_follow_the_budget():
    from shared.cloud.billboards import _plant_triangles

    m = generate("birch", seed=2, detail=0.5)
    a = _plant_triangles(m, 16, 32)
    assert a is _plant_triangles(m, 16, 32) and a[2] is None and a[4] == 16  # no trunk pair below 32
    b = _plant_triangles(m, 64, 32)
    assert b[2] is not None and b[4] == 62 and np.all(b[1].area[b[2]] == 0)
    assert np.all(_plant_triangles(m, 16, 32)[1].area[b[2]] > 0), "a budget without the pair weighs the trunk"
    with pytest.raises(ValueError, match="read-only"):
        b[1].area[0] = 1.0
