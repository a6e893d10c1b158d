"""Tests for shared.plant.importer: ez-tree OBJs, axes, errors, textures, GLB round trip,
and hierarchy recovery on synthetic trees."""
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
import trimesh
from PIL import Image

from shared.plant.importer import ModelImportError, TextureWarning, load_model, recover_hierarchy
from shared.plant.model import BARK, LEAF

EZ_TREE = Path(__file__).resolve().parents[4] / "shared" / "models" / "ez-tree"

# Triangle counts from ../shared/models/README.md.
README_COUNTS = {
    "oak_large": (12006, 10560),
    "pine_medium": (10032, 9840),
    "aspen_medium": (5088, 2112),
    "bush_1": (8880, 4992),
}

# How ez-tree 1.1.0 grew these presets (src/lib/presets/*.json and tree.js):
# branch levels, lateral children per level, whether each branch also has a
# terminal child continuing from its tip (deciduous), and leaf quads per
# last-level branch (double billboards: 2 quads per leaf, + 1 tip leaf when
# deciduous).  The OBJ lists branches breadth first, so the true hierarchy
# follows from the file order.  Last: the share of parents the importer must
# get right.  bush_1's trunk is a 0.1 m stub, smaller than the eight stems on
# it, so they hang off the biggest stem instead (8 of its 137 branches).
EZ_PRESETS = {
    "oak_large": (3, [9, 5, 3], True, 2 * (10 + 1), 0.95),
    "pine_medium": (1, [82], False, 2 * 30, 0.99),
    "aspen_medium": (2, [10, 3], True, 2 * (11 + 1), 0.95),
    "bush_1": (3, [7, 3, 2], True, 2 * (12 + 1), 0.9),
}


def _ez_path(name: str) -> Path:
    path = EZ_TREE / f"{name}.obj"
    if not path.is_file():
        pytest.skip(f"ez-tree test model not found at {path}")
    return path


_cache: dict = {}


def _ez_model(name: str):
    if name not in _cache:
        _cache[name] = load_model(_ez_path(name))
    return _cache[name]


def _leaf_kinds(model):
    return np.array([m.kind for m in model.materials])[model.material]


# ---- ez-tree models -----------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(README_COUNTS))
def test_ez_tree_triangle_counts_and_materials(name):
    model = _ez_model(name)
    bark, leaf = README_COUNTS[name]
    kinds = _leaf_kinds(model)
    assert int((kinds == BARK).sum()) == bark
    assert int((kinds == LEAF).sum()) == leaf
    by_name = {m.name: m for m in model.materials}
    assert set(by_name) == {"bark", "leaves"}
    assert by_name["leaves"].kind == LEAF and by_name["bark"].kind == BARK
    assert by_name["leaves"].translucency == pytest.approx(0.5)
    assert by_name["bark"].specular == pytest.approx(0.15)
    # The real textures, not the 4x4 fallback; leaf alpha is the leaf shape.
    for m in model.materials:
        assert m.texture.shape == (1024, 1024, 4)
    leaf_alpha = by_name["leaves"].texture[..., 3]
    assert 0.05 < (leaf_alpha < 128).mean() < 0.95
    assert leaf_alpha.min() < 10 and leaf_alpha.max() > 245
    assert (by_name["bark"].texture[..., 3] == 255).all()
    assert model.meta == {"source": str(_ez_path(name)), "up": "y", "scale": 1.0, "importer": "trimesh"}
    assert np.allclose(np.linalg.norm(model.normals, axis=1), 1, atol=1e-4)


def _descendants(parent: np.ndarray, b: int) -> set:
    """Branch b and everything below it, by walking parent links (not subtree_end)."""
    out, frontier = {b}, [b]
    while frontier:
        kids = np.flatnonzero(np.isin(parent, frontier))
        frontier = [int(k) for k in kids if k not in out]
        out.update(frontier)
    return out


@pytest.mark.parametrize("name", sorted(README_COUNTS))
def test_ez_tree_hierarchy_invariants(name):
    model = _ez_model(name)
    kinds = _leaf_kinds(model)
    nb = model.n_branches
    assert model.counts()["branches_by_level"][0] == 1  # one trunk
    assert model.level.max() >= 1
    for b in range(nb):
        start, stop = model.branch_range(b)
        below = _descendants(model.parent, b)
        inside = set(np.unique(model.branch[start:stop]).tolist())
        assert inside <= below
        # Every triangle of the sub-tree lies in the range (contiguity).
        assert int(np.isin(model.branch, list(below)).sum()) == stop - start
        for c in model.children(b):
            c_start, c_stop = model.branch_range(int(c))
            assert start <= c_start and c_stop <= stop
        if model.parent[b] >= 0:
            assert model.level[model.parent[b]] < model.level[b]
        own = slice(*model.branch_range(b, subtree=False))
        # Each branch is a bark tube; leaves only hang on branches with bark.
        assert (kinds[own] == BARK).any()
    assert np.allclose(np.linalg.norm(model.axis, axis=1), 1, atol=1e-5)
    # ez-tree grows its trunk up from the origin (bush_1 has boughs below y = 0).
    trunk = int(np.flatnonzero(model.level == 0)[0])
    height = np.ptp(model.positions[:, 1])
    assert np.linalg.norm(model.base[trunk]) < 0.05 * height
    assert model.axis[trunk, 1] > 0.5


def _truth(levels, children, terminal, n):
    """Parent (n,) of each branch in ez-tree's breadth-first order, and its level."""
    parent, level, nxt = np.full(n, -1), np.zeros(n, int), 1
    for i in range(n):
        if level[i] < levels:
            count = children[level[i]] + int(terminal)
            parent[nxt:nxt + count], level[nxt:nxt + count] = i, level[i] + 1
            nxt += count
    assert nxt == n, "branch count does not match the preset"
    return parent, level


@pytest.mark.parametrize("name", sorted(EZ_PRESETS))
def test_ez_tree_hierarchy_matches_generator(name):
    levels, children, terminal, quads_per_twig, min_right = EZ_PRESETS[name]
    model = _ez_model(name)
    kinds = _leaf_kinds(model)
    nb = model.n_branches
    # A branch's place in the file: its bark vertices are written in file order.
    first_vertex = np.full(nb, np.iinfo(np.int64).max)
    bark = kinds == BARK
    np.minimum.at(first_vertex, model.branch[bark], model.triangles[bark].min(1).astype(np.int64))
    file_order = np.argsort(first_vertex)
    file_index = np.empty(nb, int)
    file_index[file_order] = np.arange(nb)
    true_parent, true_level = _truth(levels, children, terminal, nb)
    ours = np.where(model.parent >= 0, file_index[np.maximum(model.parent, 0)], -1)[file_order]
    assert (ours == true_parent).mean() >= min_right

    # Leaves: quads in file order belong to last-level branches in file order.
    leaf = ~bark
    quad_first = model.triangles[leaf].min(1).astype(np.int64)
    order = np.argsort(quad_first, kind="stable")
    leaf_branch = file_index[model.branch[leaf][order]][::2]  # two triangles a quad
    twigs = np.flatnonzero(true_level == levels)
    true_owner = twigs[np.arange(len(leaf_branch)) // quads_per_twig]
    assert (leaf_branch == true_owner).mean() >= 0.97


# ---- axes and scale --------------------------------------------------------------------

def test_up_axis_rotates_positions_and_normals():
    path = _ez_path("aspen_medium")
    y_up = _ez_model("aspen_medium")
    z_up = load_model(path, up="z")
    x_up = load_model(path, up="x")
    # Same vertex order: (x, y, z) -> (x, z, -y) and (x, y, z) -> (-y, x, z).
    p, n = y_up.positions, y_up.normals
    assert np.allclose(z_up.positions, np.c_[p[:, 0], p[:, 2], -p[:, 1]], atol=1e-5)
    assert np.allclose(z_up.normals, np.c_[n[:, 0], n[:, 2], -n[:, 1]], atol=1e-5)
    assert np.allclose(x_up.positions, np.c_[-p[:, 1], p[:, 0], p[:, 2]], atol=1e-5)
    ext_y, ext_z = np.ptp(y_up.bounds(), axis=0), np.ptp(z_up.bounds(), axis=0)
    assert ext_z[1] == pytest.approx(ext_y[2], rel=1e-5)
    assert ext_z[2] == pytest.approx(ext_y[1], rel=1e-5)
    assert ext_z[0] == pytest.approx(ext_y[0], rel=1e-5)
    assert z_up.n_triangles == y_up.n_triangles and z_up.meta["up"] == "z"


def test_scale_doubles_bounds():
    path = _ez_path("aspen_medium")
    model = load_model(path, scale=2.0)
    assert np.allclose(model.bounds(), 2 * _ez_model("aspen_medium").bounds(), rtol=1e-5, atol=1e-5)
    assert model.meta["scale"] == 2.0


@pytest.mark.parametrize("kwargs, shown", [
    ({"up": "w"}, "'w'"), ({"up": "Z"}, "'Z'"), ({"up": None}, "None"),
    ({"scale": 0}, "0"), ({"scale": -2.5}, "-2.5"), ({"scale": float("inf")}, "inf"),
    ({"scale": float("nan")}, "nan"), ({"scale": "big"}, "'big'"),
])
def test_bad_up_or_scale(tmp_path, kwargs, shown):
    path = tmp_path / "tri.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(ValueError, match=re.escape(shown)):
        load_model(path, **kwargs)


# ---- errors ------------------------------------------------------------------------------

def _png_bytes(rgba: np.ndarray) -> bytes:
    import io

    buf = io.BytesIO()
    Image.fromarray(rgba).save(buf, format="PNG")
    return buf.getvalue()


@pytest.mark.parametrize("name, content", [
    ("garbage.obj", "this is not\x00 an OBJ file {{{ 12 x y\nfoo bar\n"),
    ("empty.obj", "# nothing here\no empty\n"),
    ("points.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"),
    ("lines.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nl 1 2 3\n"),
    ("image.glb", None),
    ("image.png", None),
    ("broken.gltf", '{"asset": {"version": "2.0"}, "meshes": [{"primitives": [{"attributes": {"POSITION": 7}}]}]}'),
    ("badindex.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99\n"),
    ("nan.obj", "v 0 nan 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"),
])
def test_bad_files_raise_value_error_naming_the_file(tmp_path, name, content):
    path = tmp_path / name
    if content is None:  # a PNG image under a mesh name
        path.write_bytes(_png_bytes(np.zeros((8, 8, 4), np.uint8)))
    else:
        path.write_text(content)
    with pytest.raises(ModelImportError, match=re.escape(name)):
        load_model(path)


def test_missing_file(tmp_path):
    path = tmp_path / "no_such_tree.obj"
    with pytest.raises(ValueError, match="no_such_tree.obj"):
        load_model(path)


def test_truncated_glb(tmp_path):
    good = tmp_path / "box.glb"
    good.write_bytes(trimesh.Scene(trimesh.creation.box()).export(file_type="glb"))
    cut = tmp_path / "cut.glb"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ValueError, match="cut.glb"):
        load_model(cut)


# ---- materials and textures ---------------------------------------------------------------

_QUAD_OBJ = """mtllib {mtl}
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0 0 1
v 1 0 1
v 1 1 1
v 0 1 1
vt 0 0
vt 1 0
vt 1 1
vt 0 1
vn 0 0 1
usemtl {first}
f 1/1/1 2/2/1 3/3/1
f 1/1/1 3/3/1 4/4/1
usemtl {second}
f 5/1/1 6/2/1 7/3/1
f 5/1/1 7/3/1 8/4/1
"""


def test_missing_texture_warns_and_falls_back(tmp_path):
    (tmp_path / "m.mtl").write_text(
        "newmtl wood\nKd 0.2 0.6 0.1\nmap_Kd textures/nothere.png\n\n"
        "newmtl leaves\nKd 1 1 1\nmap_Kd gone.png\n")
    obj = tmp_path / "plant.obj"
    obj.write_text(_QUAD_OBJ.format(mtl="m.mtl", first="wood", second="leaves"))
    with pytest.warns(TextureWarning) as record:
        model = load_model(obj)
    messages = [str(w.message) for w in record]
    assert any("'wood'" in m and "nothere.png" in m and "plant.obj" in m for m in messages)
    assert any("'leaves'" in m and "gone.png" in m for m in messages)
    mats = {m.name: m for m in model.materials}
    assert mats["wood"].texture.shape == (4, 4, 4) and mats["wood"].kind == BARK
    assert tuple(mats["wood"].texture[0, 0]) == (51, 153, 26, 255)  # the stated Kd
    leaf = mats["leaves"]
    assert leaf.kind == LEAF and leaf.texture.shape == (4, 4, 4)  # named like a leaf
    r, g, b, a = leaf.texture[0, 0]
    assert g > r and g > b and a == 255  # white Kd says nothing: the green fallback
    assert model.n_triangles == 4


def test_alpha_map_and_name_classify_materials(tmp_path):
    opaque = np.full((16, 16, 3), (90, 140, 60), np.uint8)
    Image.fromarray(opaque).save(tmp_path / "colour.png")
    mask = np.zeros((8, 8), np.uint8)
    mask[2:6, 2:6] = 255  # a leaf shape in a separate map_d, smaller than the colour map
    Image.fromarray(mask).save(tmp_path / "mask.png")
    (tmp_path / "m.mtl").write_text(
        "newmtl card\nmap_Kd colour.png\nmap_d mask.png\n\n"
        "newmtl Foliage_01\nmap_Kd colour.png\n")
    obj = tmp_path / "cards.obj"
    obj.write_text(_QUAD_OBJ.format(mtl="m.mtl", first="card", second="Foliage_01"))
    with warnings.catch_warnings():
        warnings.simplefilter("error", TextureWarning)
        model = load_model(obj)
    mats = {m.name: m for m in model.materials}
    card = mats["card"]
    assert card.kind == LEAF  # by its alpha, its name says nothing
    assert card.texture.shape == (16, 16, 4)
    assert (card.texture[..., 3] < 128).mean() == pytest.approx(0.75, abs=0.1)
    assert (card.texture[..., :3] == (90, 140, 60)).all()
    assert mats["Foliage_01"].kind == LEAF  # by name, its texture is opaque
    assert (mats["Foliage_01"].texture[..., 3] == 255).all()


def test_opaque_unnamed_material_is_bark(tmp_path):
    Image.fromarray(np.full((4, 4, 3), 120, np.uint8)).save(tmp_path / "c.png")
    (tmp_path / "m.mtl").write_text("newmtl mat_a\nmap_Kd c.png\n")
    # trimesh names a one-material OBJ's mesh after the file: that is no leaf hint.
    obj = tmp_path / "leafy_oak.obj"
    obj.write_text(_QUAD_OBJ.format(mtl="m.mtl", first="mat_a", second="mat_a"))
    model = load_model(obj)
    assert [m.kind for m in model.materials] == [BARK]


# ---- glTF / GLB ------------------------------------------------------------------------

def _export_glb(model, path: Path, transform=None) -> Path:
    scene = trimesh.Scene()
    for i, mat in enumerate(model.materials):
        sel = model.material == i
        used = np.unique(model.triangles[sel])
        remap = np.full(len(model.positions), -1)
        remap[used] = np.arange(len(used))
        visual = trimesh.visual.TextureVisuals(
            uv=model.uvs[used],
            material=trimesh.visual.material.PBRMaterial(name=mat.name, baseColorTexture=Image.fromarray(mat.texture)))
        mesh = trimesh.Trimesh(model.positions[used], remap[model.triangles[sel]],
                               vertex_normals=model.normals[used], visual=visual, process=False)
        scene.add_geometry(mesh, geom_name=mat.name, transform=transform)
    path.write_bytes(scene.export(file_type="glb"))
    return path


def test_glb_round_trip(tmp_path):
    model = _ez_model("aspen_medium")
    path = _export_glb(model, tmp_path / "aspen.glb")
    with warnings.catch_warnings():
        warnings.simplefilter("error", TextureWarning)
        again = load_model(path)
    assert again.n_triangles == model.n_triangles
    assert again.counts()["bark_triangles"] == model.counts()["bark_triangles"]
    assert again.counts()["leaf_triangles"] == model.counts()["leaf_triangles"]
    assert again.n_branches == model.n_branches
    assert np.allclose(again.bounds(), model.bounds(), atol=1e-4)
    leaves = next(m for m in again.materials if m.kind == LEAF)
    original = next(m for m in model.materials if m.kind == LEAF)
    assert np.array_equal(leaves.texture, original.texture)


def test_glb_node_transform_is_baked(tmp_path):
    model = _ez_model("aspen_medium")
    turn = trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0])
    turn[:3, 3] = [10.0, 2.0, -3.0]
    again = load_model(_export_glb(model, tmp_path / "moved.glb", transform=turn))
    lo, hi = model.bounds()
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    moved = corners @ turn[:3, :3].T + turn[:3, 3]
    assert np.allclose(again.bounds(), [moved.min(0), moved.max(0)], atol=1e-3)


# ---- synthetic hierarchy ------------------------------------------------------------------

def _tube(radius, p0, p1, sections=12):
    return trimesh.creation.cylinder(radius=radius, segment=[p0, p1], sections=sections)


def _quad(stem, up, side, size):
    """Two triangles of a leaf card whose bottom edge is centred on ``stem``."""
    stem, up, side = (np.asarray(v, float) for v in (stem, up, side))
    v = np.array([stem - side * size / 2, stem + side * size / 2, stem + side * size / 2 + up * size,
                  stem - side * size / 2 + up * size])
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def _synthetic_tree(seed=0):
    """A trunk, two branches, a sub-branch and leaves; faces and vertices shuffled.

    Returns positions, triangles, is_leaf, the true branch of every triangle
    (0 trunk, 1 A, 2 B, 3 C) and the true parents.
    """
    parts = [
        (_tube(0.30, [0, 0, 0], [0, 6, 0]), 0),              # trunk
        (_tube(0.12, [0, 2.5, 0], [2.2, 4.2, 0]), 1),         # A starts on the trunk's axis
        (_tube(0.10, [-0.28, 3.8, 0], [-2.0, 5.2, 0.4]), 2),  # B starts on the trunk's surface
        (_tube(0.05, [1.1, 3.35, 0], [1.4, 4.6, 0.9], sections=8), 3),  # C on A
    ]
    leaves = [  # (stem, owner)
        ([1.35, 4.45, 0.78], 3), ([1.25, 3.9, 0.45], 3), ([1.4, 4.6, 0.9], 3),
        ([-1.9, 5.15, 0.38], 2),
    ]
    pos, tris, leaf, owner = [], [], [], []
    n = 0
    for mesh, b in parts:
        pos.append(mesh.vertices)
        tris.append(mesh.faces + n)
        n += len(mesh.vertices)
        leaf += [False] * len(mesh.faces)
        owner += [b] * len(mesh.faces)
    for stem, b in leaves:
        v, f = _quad(stem, [0, 1, 0], [1, 0, 0], 0.4)
        pos.append(v)
        tris.append(f + n)
        n += 4
        leaf += [True, True]
        owner += [b, b]
    pos, tris = np.concatenate(pos), np.concatenate(tris)
    leaf, owner = np.array(leaf), np.array(owner)
    rng = np.random.default_rng(seed)
    vperm = rng.permutation(len(pos))  # new index of each old vertex
    new_pos = np.empty_like(pos)
    new_pos[vperm] = pos
    fperm = rng.permutation(len(tris))
    return new_pos, vperm[tris][fperm], leaf[fperm], owner[fperm], np.array([-1, 0, 0, 1])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recover_hierarchy_on_synthetic_tree(seed):
    positions, triangles, is_leaf, owner, true_parent = _synthetic_tree(seed)
    branch, parent, base, axis = recover_hierarchy(positions, triangles, is_leaf)
    assert branch.shape == (len(triangles),) and parent.shape == (4,)
    assert base.shape == (4, 3) and axis.shape == (4, 3)
    # Map recovered ids to true ids through the bark triangles.
    ours_to_true = {}
    for ours, true in zip(branch[~is_leaf], owner[~is_leaf]):
        assert ours_to_true.setdefault(int(ours), int(true)) == true
    assert len(ours_to_true) == 4
    to_true = np.array([ours_to_true[i] for i in range(4)])
    rec_parent = np.full(4, -2)
    rec_parent[to_true] = np.where(parent >= 0, to_true[np.maximum(parent, 0)], -1)
    assert rec_parent.tolist() == true_parent.tolist()
    # Leaves go to the branch they sit on.
    assert (to_true[branch[is_leaf]] == owner[is_leaf]).all()
    # Bases at the true starts, axes towards the tips.
    start = {0: [0, 0, 0], 1: [0, 2.5, 0], 2: [-0.28, 3.8, 0], 3: [1.1, 3.35, 0]}
    tip = {0: [0, 6, 0], 1: [2.2, 4.2, 0], 2: [-2.0, 5.2, 0.4], 3: [1.4, 4.6, 0.9]}
    for ours, true in enumerate(to_true):
        assert np.linalg.norm(base[ours] - start[true]) < 0.05
        direction = np.subtract(tip[true], start[true])
        assert axis[ours] @ direction / np.linalg.norm(direction) > 0.95
        assert np.linalg.norm(axis[ours]) == pytest.approx(1)


def test_recover_hierarchy_on_triangle_soup():
    """Every triangle with its own vertices (a flat-shaded export): welded by position."""
    positions, triangles, is_leaf, owner, true_parent = _synthetic_tree(3)
    soup = positions[triangles].reshape(-1, 3)
    branch, parent, _, _ = recover_hierarchy(soup, np.arange(len(soup)).reshape(-1, 3), is_leaf)
    assert len(parent) == 4
    to_true = np.empty(4, int)
    to_true[branch[~is_leaf]] = owner[~is_leaf]
    assert (to_true[branch] == owner).all()
    rec_parent = np.full(4, -2)
    rec_parent[to_true] = np.where(parent >= 0, to_true[np.maximum(parent, 0)], -1)
    assert rec_parent.tolist() == true_parent.tolist()


def test_recover_hierarchy_separate_stems_are_roots():
    meshes = [_tube(0.2, [0, 0, 0], [0, 5, 0]), _tube(0.15, [3, 0, 0], [3.5, 4, 0]),
              _tube(0.05, [0, 3, 0], [1, 4, 0])]
    pos = np.concatenate([m.vertices for m in meshes])
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])
    tris = np.concatenate([m.faces + o for m, o in zip(meshes, offsets)])
    owner = np.repeat([0, 1, 2], [len(m.faces) for m in meshes])
    branch, parent, _, _ = recover_hierarchy(pos, tris, np.zeros(len(tris), bool))
    ids = [int(branch[owner == k][0]) for k in range(3)]
    assert parent[ids[0]] == -1 and parent[ids[1]] == -1  # a bush: two stems
    assert parent[ids[2]] == ids[0]


def test_recover_hierarchy_without_bark():
    quads = [_quad([x, 1.0 + x, 0], [0, 1, 0], [1, 0, 0], 0.5) for x in (0.0, 1.0, 2.0)]
    pos = np.concatenate([v for v, _ in quads])
    tris = np.concatenate([f + 4 * i for i, (_, f) in enumerate(quads)])
    branch, parent, base, axis = recover_hierarchy(pos, tris, np.ones(len(tris), bool))
    assert (branch == 0).all() and parent.tolist() == [-1]
    assert np.allclose(base, [[(-0.25 + 2.25) / 2, 1.0, 0.0]])
    assert np.allclose(axis, [[0, 1, 0]])


def test_recover_hierarchy_leaf_only_file_imports(tmp_path):
    Image.fromarray(np.zeros((4, 4, 4), np.uint8)).save(tmp_path / "a.png")
    (tmp_path / "m.mtl").write_text("newmtl leaf\nmap_Kd a.png\n")
    obj = tmp_path / "leaves.obj"
    obj.write_text("mtllib m.mtl\nusemtl leaf\nv 0 1 0\nv 1 1 0\nv 1 2 0\nvt 0 0\nvt 1 0\nvt 1 1\nf 1/1 2/2 3/3\n")
    model = load_model(obj)
    assert model.n_branches == 1 and model.counts()["leaf_triangles"] == 1


@pytest.mark.parametrize("args, match", [
    ((np.zeros((3, 2)), [[0, 1, 2]], [False]), "positions"),
    ((np.zeros((3, 3)), [[0, 1, 3]], [False]), "indices"),
    ((np.zeros((3, 3)), [[0, 1]], [False]), "triangles"),
    ((np.zeros((3, 3)), np.zeros((0, 3), int), np.zeros(0, bool)), "no triangles"),
    ((np.zeros((3, 3)), [[0, 1, 2]], [False, True]), "is_leaf"),
    ((np.zeros((3, 3)), [[0.0, 1.0, 2.0]], [False]), "integer"),
    ((np.full((3, 3), np.nan), [[0, 1, 2]], [False]), "NaN"),
])
def test_recover_hierarchy_checks_inputs(args, match):
    with pytest.raises(ValueError, match=match):
        recover_hierarchy(*args)


def test_mirroring_node_keeps_triangles_facing_out(tmp_path):
    box = trimesh.creation.box()
    mirror = np.diag([-1.0, 1.0, 1.0, 1.0])
    mirror[:3, 3] = [5.0, 0.0, 0.0]
    path = tmp_path / "mirrored.glb"
    path.write_bytes(_scene_with(box, mirror).export(file_type="glb"))
    with pytest.warns(TextureWarning):  # an untextured box
        model = load_model(path)
    p = model.positions.astype(float)
    t = model.triangles.astype(int)
    face_normal = np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]])
    outward = p[t].mean(1) - p.mean(0)
    assert ((face_normal * outward).sum(1) > 0).all()
    assert np.allclose(model.bounds(), [[4.5, -0.5, -0.5], [5.5, 0.5, 0.5]], atol=1e-6)


def _scene_with(mesh, transform):
    scene = trimesh.Scene()
    scene.add_geometry(mesh, transform=transform)
    return scene
