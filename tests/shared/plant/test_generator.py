import numpy as np
import pytest

from shared.plant.generator import generate
from shared.plant.model import PlantModel
from shared.plant.species import PRESETS


def check_hierarchy(m: PlantModel) -> None:
    """The invariants the billboard-cloud builder relies on."""
    assert np.all(np.diff(m.branch) >= 0), "triangles not in hierarchical order"
    for b in range(m.n_branches):
        start, stop = m.branch_range(b)
        # contiguous: exactly the triangles whose branch lies in the sub-tree id range
        in_sub = (m.branch >= b) & (m.branch < m.subtree_end[b])
        assert in_sub.sum() == stop - start and in_sub[start:stop].all()
        for c in m.children(b):
            cs, ce = m.branch_range(int(c))
            assert start <= cs and ce <= stop
            assert m.level[c] == m.level[b] + 1
        p = m.parent[b]
        assert p == -1 or m.level[p] < m.level[b]
    leaf = m.leaf_mask
    assert np.all((m.branch[leaf] >= 0) & (m.branch[leaf] < m.n_branches))


@pytest.mark.parametrize("name", list(PRESETS))
def test_presets_hierarchy(name):
    m = generate(name, seed=7)
    check_hierarchy(m)
    c = m.counts()
    assert c["leaf_triangles"] > 0 and c["bark_triangles"] > 0
    assert np.all(np.isfinite(m.positions))
    assert np.allclose(np.linalg.norm(m.normals, axis=1), 1.0, atol=1e-3)
    assert m.bounds()[0, 1] > -0.5, "plants grow up from the ground"


@pytest.mark.parametrize("name", list(PRESETS))
def test_same_seed_same_bytes_other_seed_differs(name):
    a, b, c = generate(name, seed=11), generate(name, seed=11), generate(name, seed=12)
    assert a.content_hash() == b.content_hash()
    assert a.positions.tobytes() == b.positions.tobytes()
    assert a.content_hash() != c.content_hash()


def test_triangle_budget_and_detail_knob():
    fern = generate("fern").n_triangles
    assert 500 <= fern <= 2500
    oak = [generate("oak", seed=s).n_triangles for s in range(5)]
    assert np.median(oak) >= 100_000 and min(oak) >= 85_000
    low, mid, high = (generate("oak", detail=d).n_triangles for d in (0.25, 1.0, 2.0))
    assert low < mid / 2 and high > mid * 1.5


def test_multi_stem_and_whorls():
    hazel = generate("hazel")
    assert (hazel.parent == -1).sum() == PRESETS["hazel"].stems
    spruce = generate("spruce")
    assert spruce.counts()["branches_by_level"][1] >= 60


def test_bad_arguments():
    with pytest.raises(ValueError, match="unknown species"):
        generate("baobab")
    with pytest.raises(ValueError, match="detail"):
        generate("oak", detail=0)
    with pytest.raises(ValueError, match="seed"):
        generate("oak", seed=1.5)
