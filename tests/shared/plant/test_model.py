import numpy as np
import pytest

from shared.plant.generator import generate
from shared.plant.model import BARK, LEAF, Material, PlantModel


def tiny(parent=(-1, 0, 0, 2), tri_branch=(0, 0, 1, 2, 3)):
    tex = np.full((4, 4, 4), 255, np.uint8)
    n = len(tri_branch)
    pos = np.random.default_rng(0).normal(size=(3 * n, 3))
    return dict(
        positions=pos, normals=np.tile([0, 1, 0], (3 * n, 1)), uvs=np.zeros((3 * n, 2)),
        triangles=np.arange(3 * n).reshape(n, 3), material=np.zeros(n),
        branch=np.array(tri_branch), parent=np.array(parent),
        base=np.zeros((len(parent), 3)), axis=np.tile([0, 1, 0], (len(parent), 1)),
        materials=(Material("bark", BARK, tex),),
    )


def test_from_unordered_makes_subtrees_contiguous():
    # Branch 3 is a child of 0 but listed last; triangles interleave branches.
    kw = tiny(parent=(-1, 0, 1, 0), tri_branch=(3, 0, 2, 1, 3, 0))
    m = PlantModel.from_unordered(**kw)
    assert list(m.parent) == [-1, 0, 1, 0]
    assert list(m.level) == [0, 1, 2, 1]
    assert np.all(np.diff(m.branch) >= 0)
    assert m.branch_range(0) == (0, 6)
    s1 = m.branch_range(1)
    s2 = m.branch_range(2)
    assert s1[0] <= s2[0] and s2[1] <= s1[1]
    assert m.branch_range(1, subtree=False)[1] - m.branch_range(1, subtree=False)[0] == 1


def test_validation_names_the_problem():
    kw = tiny()
    kw["parent"] = np.array([-1, 2, 0, 2])  # parent id larger than child id
    with pytest.raises(ValueError, match="pre-order"):
        PlantModel(level=np.zeros(4), **kw)
    kw = tiny()
    kw["triangles"] = kw["triangles"] + 100
    with pytest.raises(ValueError, match="triangles index vertex"):
        PlantModel.from_unordered(**kw)
    with pytest.raises(ValueError, match="texture"):
        Material("x", LEAF, np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="kind"):
        Material("x", 7, np.zeros((4, 4, 4), np.uint8))


def test_save_load_is_bit_exact(tmp_path):
    m = generate("hazel", seed=3, detail=0.5)
    path = m.save(tmp_path / "hazel.npz")
    back = PlantModel.load(path)
    for key in PlantModel._ARRAYS:
        a, b = getattr(m, key), getattr(back, key)
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), key
    for ma, mb in zip(m.materials, back.materials):
        assert (ma.name, ma.kind, ma.specular, ma.translucency) == (mb.name, mb.kind, mb.specular, mb.translucency)
        assert ma.texture.tobytes() == mb.texture.tobytes()
    assert back.meta == m.meta and back.name == m.name
    assert back.content_hash() == m.content_hash()
    assert not list(tmp_path.glob("*.tmp"))


def test_load_rejects_garbage(tmp_path):
    p = tmp_path / "bad.npz"
    p.write_bytes(b"not a zip at all")
    with pytest.raises(ValueError, match="not a cloudforest plant file"):
        PlantModel.load(p)
    good = generate("fern").to_bytes()
    with pytest.raises(ValueError):
        PlantModel.from_bytes(good[: len(good) // 2])
