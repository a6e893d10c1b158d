import numpy as np
import pytest

from shared.cloud.billboards import plan_billboards
from shared.cloud.boxes import OrientedBox
from shared.cloud.planes import (allocate, cluster_options, fit_planes, leaf_groups, plane_errors, triangles_of,
                                 turn_onto_planes)
from shared.plant.generator import generate


def leaves(normals, centres, size=0.1):
    """One small triangle per (normal, centre)."""
    out = []
    for n, c in zip(normals, centres):
        n = np.asarray(n, float) / np.linalg.norm(n)
        u = np.cross(n, [0.3, 1.0, 0.2])
        u /= np.linalg.norm(u)
        v = np.cross(n, u)
        out.append([c, c + size * u, c + size * v])
    return np.array(out, float)


def test_every_triangle_is_baked_on_exactly_one_plane():
    m = generate("hazel", seed=1, detail=0.5)
    for method in ("hierarchy", "kmeans", "isodata"):
        plans, _ = plan_billboards(m, method, 32)
        tris = np.concatenate([p.triangles for p in plans])
        assert len(plans) <= 32
        assert np.array_equal(np.sort(tris), np.arange(m.n_triangles)), method
        assert all(len(p.triangles) for p in plans), "a plane that receives nothing is not emitted"


def test_a_triangle_goes_to_the_plane_parallel_to_it():
    v = leaves([[0, 0, 1], [1, 0, 0], [0, 1, 0]], np.zeros((3, 3)))
    tris = triangles_of(v, np.arange(3))
    fit = fit_planes(tris, np.eye(3)[::-1], np.zeros(3), iterations=0)
    assert np.allclose(np.abs(fit.normals[fit.owner]), [[0, 0, 1], [1, 0, 0], [0, 1, 0]], atol=1e-9)
    e = plane_errors(tris, np.eye(3), np.zeros(3))
    assert np.all(np.argmin(e, axis=1) == [2, 0, 1])


def test_bark_prefers_a_plane_that_holds_its_axis():
    v = leaves([[1, 0, 0]], [[0, 0, 0]])
    tris = triangles_of(v, np.zeros(1, int), axis=np.array([[0.0, 1.0, 0.0]]))
    e = plane_errors(tris, np.array([[0, 1.0, 0], [0, 0, 1.0]]), np.zeros(2))
    assert e[0, 1] < e[0, 0], "a plane normal to the branch axis would show it as a line"


def test_planes_are_chosen_by_measured_error_within_the_budget():
    rng = np.random.default_rng(0)
    # cluster 0: flat leaves in one layer (one plane is enough); cluster 1: leaves facing three ways
    flat = leaves(np.tile([0, 0, 1.0], (30, 1)), rng.uniform(-1, 1, (30, 3)) * [1, 1, 0.01])
    mixed = leaves(np.eye(3)[np.arange(30) % 3], rng.uniform(-1, 1, (30, 3)) * 0.05)
    opts = []
    for v in (flat, mixed):
        box = OrientedBox.from_frame(np.zeros(3), np.eye(3), np.ones(3)) if v is mixed else \
            OrientedBox.from_frame(np.zeros(3), np.eye(3), [1.0, 1.0, 0.01])
        opts.append(cluster_options(triangles_of(v, np.arange(len(v))), box))
    assert len(opts[0]) == 1, "flat leaves leave the crossed planes empty"
    choice = allocate(opts, 4)
    assert choice == [0, len(opts[1]) - 1]
    chosen = sum(o[c].error for o, c in zip(opts, choice))
    assert chosen <= sum(o[0].error for o in opts), "spending the budget never raises the error"
    assert allocate(opts, 2) == [0, 0]
    with pytest.raises(ValueError, match="budget"):
        allocate(opts, 1)


def test_turned_leaves_lie_on_their_plane_and_keep_their_area():
    v = leaves([[0.3, 0.4, 0.8], [1, 0, 0]], [[0, 0, 0], [2, 0, 0]])
    groups = leaf_groups(np.arange(6).reshape(2, 3), 6)
    assert len(set(groups)) == 2
    out = turn_onto_planes(v, groups, np.array([[0, 0, 1.0], [0, 0, 1.0]]))
    assert np.allclose(np.ptp(out[..., 2], axis=1), 0, atol=1e-9)
    area = lambda t: 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)
    assert np.allclose(area(out), area(v))
    assert np.allclose(out.mean(1), v.mean(1))


def test_the_trunk_is_a_crossed_pair_and_every_other_triangle_on_one_plane():
    from shared.cloud.billboards import trunk_triangles

    m = generate("birch", seed=1, detail=0.5)
    trunk = trunk_triangles(m)
    assert trunk is not None and len(trunk) > 10
    plans, info = plan_billboards(m, "hierarchy", 32, trunk_pair_from=32)
    assert info["trunk_pair"] and len(plans) <= 32
    pair = [p for p in plans if np.array_equal(np.sort(p.triangles), trunk)]
    assert len(pair) == 2, "the trunk is baked on exactly two planes"
    n = np.array([p.normal / np.linalg.norm(p.normal) for p in pair])
    pts = m.positions[m.triangles[trunk]].reshape(-1, 3)
    axis = np.linalg.svd(pts - pts.mean(0), full_matrices=False)[2][0]
    assert abs(n[0] @ n[1]) < 1e-6, "the pair is perpendicular"
    assert np.all(np.abs(n @ axis) < 1e-6), "both planes hold the trunk's axis"
    rest = np.concatenate([p.triangles for p in plans if not any(p is q for q in pair)])
    others = np.setdiff1d(np.arange(m.n_triangles), trunk)
    assert np.array_equal(np.sort(rest), others), "every other triangle on exactly one plane, the trunk on none"
    _, info = plan_billboards(m, "hierarchy", 32, trunk_pair_from=64)
    assert not info["trunk_pair"], "below its budget there is no pair"
