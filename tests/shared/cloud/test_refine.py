import numpy as np
import pytest

from shared.cloud.billboards import FIRST_FRACTIONS, best_plane_billboards
from shared.cloud.boxes import OrientedBox
from shared.cloud.planes import allocate, cluster_options, plane_errors, triangles_of
from shared.cloud.refine import SplitChain, polish, refine_allocation, split_once, weighted_median
from shared.plant.generator import generate


def leaves(normals, centres, size=0.1):
    """One small triangle per (normal, centre)."""
    n = np.asarray(normals, float)
    n /= np.linalg.norm(n, axis=1)[:, None]
    u = np.cross(n, [0.3, 1.0, 0.2])
    u /= np.linalg.norm(u, axis=1)[:, None]
    c = np.asarray(centres, float)
    return np.stack([c, c + size * u, c + size * np.cross(n, u)], 1)


def layers(n=40, depths=(-1.0, 1.0), seed=0):
    """Leaves facing +z in thin layers at the given depths, spread over x and y."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-1, 1, (n, 3)) * [1, 1, 0.0]
    centres[:, 2] = np.asarray(depths)[np.arange(n) % len(depths)]
    v = leaves(np.tile([0, 0, 1.0], (n, 1)), centres)
    return triangles_of(v, np.arange(n))


def recomputed_error(tris, fit) -> float:
    """A fit's error from its planes and owners alone, not from what it says of itself."""
    e = plane_errors(tris, fit.normals, fit.offsets)
    return float(e[np.arange(len(tris)), fit.owner].sum())


def test_weighted_median_matches_the_repeated_values():
    rng = np.random.default_rng(1)
    x, w = rng.normal(size=31), rng.uniform(0.5, 3.0, 31)
    m = weighted_median(x, w)
    assert m in x
    assert w[x < m].sum() <= w.sum() / 2 <= w[x <= m].sum(), "half the weight on either side"
    assert weighted_median(np.array([3.0, 1.0, 2.0]), np.ones(3)) == 2.0
    assert weighted_median(np.array([0.0, 10.0]), np.array([1.0, 3.0])) == 10.0
    with pytest.raises(ValueError, match="at least one"):
        weighted_median(np.zeros(0), np.zeros(0))


def test_a_plane_between_two_layers_splits_into_one_plane_per_layer():
    tris = layers()
    one = np.array([[0, 0, 1.0]])
    own_error = float(plane_errors(tris, one, [0.0]).sum())
    two = split_once(tris, one[0], 0.0, own_error)
    assert two is not None and two.n_planes == 2
    assert np.allclose(np.sort(two.offsets * np.sign(two.normals[:, 2])), [-1.0, 1.0], atol=1e-6)
    assert two.error < 1e-6 * own_error, "each layer lies on its plane"
    # Nothing to gain on a single layer: no split is offered.
    flat = layers(depths=(0.25,))
    assert split_once(flat, one[0], 0.25, float(plane_errors(flat, one, [0.25]).sum())) is None


def test_a_chain_adds_one_plane_per_step_and_its_errors_fall_and_are_real():
    tris = layers(n=80, depths=(-0.3, -0.1, 0.1, 0.3))
    box = OrientedBox.from_frame(np.zeros(3), np.eye(3), [1.0, 1.0, 0.3])
    start = cluster_options(tris, box)[0]
    chain = SplitChain(tris, start, max_planes=6)
    assert [o.n_planes for o in chain.options] == list(range(start.n_planes + 1, start.n_planes + 1 + len(chain.options)))
    errors = [start.error] + [o.error for o in chain.options]
    assert all(b < a for a, b in zip(errors, errors[1:])), errors
    for k, opt in enumerate(chain.options, 1):
        fit = chain.fit(k)
        assert fit.n_planes == opt.n_planes
        assert fit.error == pytest.approx(opt.error, rel=1e-9)
        assert fit.error == pytest.approx(recomputed_error(tris, fit), rel=1e-9)
    assert chain.options[-1].error < 0.05 * start.error, "four layers on their own planes"
    with pytest.raises(ValueError, match="step"):
        chain.fit(len(chain.options) + 1)


def test_refinement_never_raises_the_error_and_keeps_the_budget():
    rng = np.random.default_rng(2)
    groups = [layers(n=30, depths=(-1.0, 0.0, 1.0), seed=3), layers(n=30, depths=(0.0,), seed=4),
              triangles_of(leaves(np.eye(3)[np.arange(30) % 3], rng.uniform(-1, 1, (30, 3))), np.arange(30))]
    box = OrientedBox.from_frame(np.zeros(3), np.eye(3), [1.0, 1.0, 1.0])
    options = [cluster_options(t, box) for t in groups]
    for budget in (3, 5, 8, 16):
        choice = allocate(options, budget)
        first = sum(o[j].error for o, j in zip(options, choice))
        fits, error = refine_allocation(groups, options, choice, budget)
        assert error <= first
        assert sum(f.n_planes for f in fits) <= budget
        assert error == pytest.approx(sum(recomputed_error(t, f) for t, f in zip(groups, fits)), rel=1e-9)
        polished, after = polish(groups, fits)
        assert after <= error
        assert after == pytest.approx(sum(recomputed_error(t, f) for t, f in zip(groups, polished)), rel=1e-9)
    with pytest.raises(ValueError, match="chain_factor"):
        refine_allocation(groups, options, allocate(options, 8), 8, chain_factor=0)


@pytest.mark.parametrize("plant,budget", [("fern", 16), ("fern", 64), ("hazel", 8), ("hazel", 32), ("birch", 16)])
def test_refined_plants_have_no_more_error_than_unrefined(plant, budget):
    m = generate(plant, seed=0, detail=0.4)
    for fractions in (None, FIRST_FRACTIONS):
        plain, plain_info = best_plane_billboards(m, "hierarchy", budget, cluster_fractions=fractions or FIRST_FRACTIONS,
                                                  refine=False)
        plans, info = best_plane_billboards(m, "hierarchy", budget, cluster_fractions=fractions, refine=True)
        assert len(plans) <= budget
        assert info["plane_error"] <= info["first_error"] + 1e-12
        if fractions is not None:  # the same labellings: refinement can only lower the least error
            assert info["plane_error"] <= plain_info["plane_error"] + 1e-12


def test_refinement_is_deterministic():
    m = generate("hazel", seed=3, detail=0.4)
    a, ia = best_plane_billboards(m, "hierarchy", 24)
    b, ib = best_plane_billboards(m, "hierarchy", 24)
    assert ia == ib
    assert len(a) == len(b)
    for pa, pb in zip(a, b):
        assert np.array_equal(pa.corners, pb.corners) and np.array_equal(pa.triangles, pb.triangles)


def test_the_atlas_error_grows_with_the_quads_it_must_hold():
    from shared.cloud.billboards import BillboardPlan, quad, texel_error

    tris = layers()
    def plans(n, half):
        return [BillboardPlan(quad(np.zeros(3), [1, 0, 0], [0, 1, 0], half, half), np.array([0, 0, 1.0]), 0,
                              np.arange(len(tris)), 0.1) for _ in range(n)]
    target = 200.0
    roomy = texel_error(tris, plans(4, 0.5), (4096 ** 2, target))
    assert roomy == pytest.approx(tris.depth_weight.sum() / target), "at the target density: one texel's worth"
    assert texel_error(tris, plans(64, 0.5), (512 ** 2, target)) > texel_error(tris, plans(16, 0.5), (512 ** 2, target)) > roomy
    with pytest.raises(ValueError, match="texels"):
        texel_error(tris, plans(1, 0.5), (0, target))
