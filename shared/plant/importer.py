"""Import plant meshes (OBJ, glTF, GLB) through trimesh into a :class:`PlantModel`.

:func:`load_model` reads a file, bakes its scene graph, turns its materials
into bark or leaf :class:`Material` s and recovers the branch hierarchy.

Files made by tree generators usually carry no hierarchy (ez-tree OBJs are one
``branches`` and one ``leaves`` object), so :func:`recover_hierarchy` rebuilds
one from the geometry alone: each connected bark tube is a branch; its centre
line is traced; it hangs off the bigger branch its base sits in (or else the
nearest bigger one); each leaf joins the branch its stem sits on.

Shapes: V vertices, T triangles, B branches.
"""
from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from shared.plant.model import BARK, KIND_NAMES, LEAF, Material, PlantModel

__all__ = ["load_model", "recover_hierarchy", "ModelImportError", "TextureWarning"]


class ModelImportError(ValueError):
    """A file could not be imported as a plant; the message names the file."""


class TextureWarning(UserWarning):
    """A material's texture could not be loaded and a flat colour stands in."""


# Rotations that take the file's up axis to +Y (proper rotations, det +1).
_UP = {
    "x": np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),  # (x,y,z) -> (-y, x, z)
    "y": np.eye(3),
    "z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),  # (x,y,z) -> (x, z, -y)
}
_LEAF_NAME = re.compile(r"leaf|leaves|foliage|needle|frond|blade|petal", re.IGNORECASE)
# A texture is an alpha-tested leaf card when this share of texels is cut away.
_LEAF_ALPHA_FRACTION = 0.1
_FALLBACK_RGB = {BARK: (110, 80, 50), LEAF: (70, 120, 45)}
_MATERIAL_LOOK = {  # kind -> Material keyword arguments
    BARK: dict(specular=0.15, shininess=16.0, translucency=0.0),
    LEAF: dict(specular=0.05, shininess=8.0, translucency=0.5),
}
# Colours that mean "no colour given": trimesh's default grey and the white
# that exporters write next to a texture (ez-tree writes Kd 1 1 1).
_NO_COLOUR = ((102, 102, 102), (255, 255, 255))


# ---- hierarchy recovery ------------------------------------------------------

def _components(tris: np.ndarray, n_vertices: int) -> np.ndarray:
    """Connected components of triangles sharing vertex indices.

    tris (M, 3) int -> (M,) int64 labels 0..C-1.
    """
    if len(tris) == 0:
        return np.zeros(0, np.int64)
    rows = np.concatenate([tris[:, 0], tris[:, 1]])
    cols = np.concatenate([tris[:, 1], tris[:, 2]])
    graph = sparse.coo_matrix((np.ones(len(rows), np.int32), (rows, cols)), shape=(n_vertices, n_vertices)).tocsr()
    _, vlabel = connected_components(graph, directed=False)
    return np.unique(vlabel[tris[:, 0]], return_inverse=True)[1].ravel()


def _weld(positions: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Re-index tris (M, 3) so that vertices at the same position share an index."""
    used = np.unique(tris)
    p = positions[used]
    tol = 1e-6 * max(float(np.ptp(p, axis=0).max()), 1e-12)
    key = np.round(p / tol).astype(np.int64)
    inverse = np.unique(key, axis=0, return_inverse=True)[1].ravel()
    remap = np.zeros(len(positions), np.int64)
    remap[used] = inverse
    return remap[tris]


def _bincount3(idx: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Per-group sums of (N, 3) values -> (n, 3)."""
    return np.stack([np.bincount(idx, values[:, j], n) for j in range(3)], 1)


def _branch_shape(positions: np.ndarray, tris: np.ndarray, label: np.ndarray, nb: int, slices: int = 16):
    """Axis, thickness, ends and centre line of each branch.

    positions (V, 3); tris (M, 3) bark triangles; label (M,) their branch in [0, nb).
    Returns a dict: axis (nb, 3) unit, unoriented (PCA); thickness (nb,) mean
    distance of the vertices to the branch's centre line; length (nb,) along
    the surface; ends (2, nb, 3) the two end points on the centre line;
    end_radius (2, nb); and the centre line as points sk_points (S, 3) with
    radius sk_radius (S,) and branch sk_branch (S,), in order along each branch.
    """
    # Weld coincident vertices within each branch: seam duplicates would bias
    # ring centroids (ez-tree twigs have 3 segments plus a duplicate) and cut
    # the surface open for the geodesic distances below.
    nv = len(positions)
    vbranch = np.full(nv, -1, np.int64)
    vbranch[tris] = label[:, None]
    used = np.flatnonzero(vbranch >= 0)
    scale = max(float(np.ptp(positions[used], axis=0).max()), 1e-12)
    key = np.column_stack([vbranch[used], np.round(positions[used] / (1e-7 * scale)).astype(np.int64)])
    _, rep, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    local = np.full(nv, -1, np.int64)
    local[used] = inverse.ravel()
    p, b, tris = positions[used[rep]], vbranch[used[rep]], local[tris]
    count = np.bincount(b, minlength=nb).astype(float)
    centre = _bincount3(b, p, nb) / count[:, None]
    d = p - centre[b]
    cov = np.empty((nb, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            cov[:, i, j] = cov[:, j, i] = np.bincount(b, d[:, i] * d[:, j], nb)
    spread, vectors = np.linalg.eigh(cov)
    axis = vectors[:, :, 2]
    t = np.einsum("ij,ij->i", d, axis[b])
    tmin = np.full(nb, np.inf)
    np.minimum.at(tmin, b, t)
    t -= tmin[b]
    extent = np.zeros(nb)
    np.maximum.at(extent, b, t)

    # Slices are cut by distance along the surface from one end, not along the
    # PCA axis: ez-tree's gnarly branches curve so much that axis slices cut
    # across several rings and make thin branches look thick.  The seed is a
    # thin band at one end of the PCA axis, as wide as a rough radius.
    rough = np.sqrt(np.maximum(spread[:, :2].sum(1), 0) / count)
    seeds = np.flatnonzero(t <= np.minimum(0.5 * rough, 0.1 * extent)[b])
    edges = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    edges = np.unique(edges, axis=0)  # a shared edge listed twice would sum to double length
    w = np.linalg.norm(p[edges[:, 0]] - p[edges[:, 1]], axis=1) + 1e-9 * scale  # 0 would drop the edge
    graph = sparse.coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(len(p), len(p))).tocsr()
    s = dijkstra(graph, directed=False, indices=seeds, min_only=True)
    s = np.where(np.isfinite(s), s, 0.0)
    length = np.zeros(nb)
    np.maximum.at(length, b, s)

    g = b * slices + np.minimum((s / np.maximum(length[b], 1e-12) * slices).astype(np.int64), slices - 1)
    n = nb * slices
    gcount = np.bincount(g, minlength=n).astype(float)
    keep = np.flatnonzero(gcount > 0)  # slices without vertices drop out
    kcount = gcount[keep]
    kc = _bincount3(g, p, n)[keep] / kcount[:, None]
    kb = keep // slices
    slot = np.full(n, -1, np.int64)
    slot[keep] = np.arange(len(keep))
    k_of_v = slot[g]
    # A slice's centre is where its vertices' normal lines meet (least
    # squares), not its centroid: a slice boundary often cuts a ring in two,
    # and half a ring has its centroid well off the centre line.  Normals come
    # from the welded faces; their sign does not matter for a line.
    fn = np.cross(p[tris[:, 1]] - p[tris[:, 0]], p[tris[:, 2]] - p[tris[:, 0]])
    vn = np.zeros_like(p)
    for c in range(3):
        np.add.at(vn, tris[:, c], fn)
    vn /= np.maximum(np.linalg.norm(vn, axis=1), 1e-300)[:, None]
    proj = np.eye(3) - vn[:, :, None] * vn[:, None, :]  # (N, 3, 3) onto the plane across each normal
    m = np.stack([np.bincount(k_of_v, proj[:, i, j], len(keep)) for i in range(3) for j in range(3)], 1)
    m = m.reshape(-1, 3, 3)
    rhs = np.stack([np.bincount(k_of_v, (proj[:, i] * p).sum(1), len(keep)) for i in range(3)], 1)
    eps = 1e-6 * kcount  # pins whatever the normals leave free (one vertex, a flat piece) to the centroid
    kc = np.linalg.solve(m + eps[:, None, None] * np.eye(3), (rhs + eps[:, None] * kc)[..., None])[..., 0]
    # Local direction of the centre line, from the neighbouring slice centres.
    prev = np.where(np.r_[False, kb[1:] == kb[:-1]], np.arange(len(keep)) - 1, np.arange(len(keep)))
    nxt = np.where(np.r_[kb[1:] == kb[:-1], False], np.arange(len(keep)) + 1, np.arange(len(keep)))
    tangent = kc[nxt] - kc[prev]
    tlen = np.linalg.norm(tangent, axis=1)
    tangent = np.where(tlen[:, None] > 1e-12 * scale, tangent / np.maximum(tlen, 1e-300)[:, None], axis[kb])
    r = p - kc[k_of_v]
    r -= np.einsum("ij,ij->i", r, tangent[k_of_v])[:, None] * tangent[k_of_v]
    radius = np.linalg.norm(r, axis=1)
    kr = np.bincount(k_of_v, radius, len(keep)) / kcount
    thickness = np.bincount(b, radius, nb) / count

    first = np.searchsorted(kb, np.arange(nb), side="left")
    last = np.searchsorted(kb, np.arange(nb), side="right") - 1
    # Extend the centre line from the end slices' centres to their farthest
    # vertices along it, so it reaches the end rings (or caps).
    along = np.einsum("ij,ij->i", p - kc[k_of_v], tangent[k_of_v])
    lo, hi = np.zeros(len(keep)), np.zeros(len(keep))
    np.minimum.at(lo, k_of_v, along)
    np.maximum.at(hi, k_of_v, along)
    start = kc[first] + tangent[first] * lo[first, None]
    stop = kc[last] + tangent[last] * hi[last, None]
    sk_points = np.concatenate([start, kc, stop])
    sk_radius = np.concatenate([kr[first], kr, kr[last]])
    sk_branch = np.concatenate([np.arange(nb), kb, np.arange(nb)])
    order = np.lexsort((np.r_[np.full(nb, -1), keep % slices, np.full(nb, slices)], sk_branch))
    return dict(axis=axis, thickness=thickness, length=length, ends=np.stack([start, stop]),
                end_radius=np.stack([kr[first], kr[last]]),
                sk_points=sk_points[order], sk_radius=sk_radius[order], sk_branch=sk_branch[order])


def _containing(x: np.ndarray, xrank: np.ndarray, shape: dict, rank: np.ndarray, max_depth: float = 1.5,
                tie: float = 0.0):
    """The bigger branch each point lies most deeply inside.

    x (Q, 3) points; xrank (Q,) rank of the branch each point belongs to (0 =
    biggest); only branches of lower rank count.  Depth is the distance to a
    branch's centre line over its local radius: 0 on the centre line (where
    ez-tree starts a child), 1 on the surface (where most tools start one).
    The deepest holder wins; holders within ``tie`` of that depth count as
    equal and the biggest of them wins.
    Returns depth (Q,) and branch (Q,); inf and -1 where no bigger branch has
    the point within ``max_depth``.
    """
    pts, rad, sb = shape["sk_points"], shape["sk_radius"], shape["sk_branch"]
    # Centre-line segments: each point to the next one of the same branch.
    idx = np.arange(len(pts))
    nxt = np.minimum(idx + 1, len(pts) - 1)
    nxt = np.where(sb[nxt] == sb, nxt, idx)
    a, ab, ra, rb = pts, pts[nxt] - pts, rad, rad[nxt]
    mid = a + ab / 2
    reach = np.linalg.norm(ab, axis=1) / 2 + max_depth * np.maximum(ra, rb)
    # One ball search per octave of reach, so a thick trunk's long reach does
    # not make every twig segment a candidate for every point.
    octave = np.floor(np.log2(np.maximum(reach, 1e-300) / max(reach.max(), 1e-300))).clip(-30, 0)
    srank = rank[sb]
    xtree = cKDTree(x)
    qs, ss = [], []
    for o in np.unique(octave):
        sel = np.flatnonzero(octave == o)
        pairs = xtree.sparse_distance_matrix(cKDTree(mid[sel]), float(reach[sel].max()), output_type="ndarray")
        qs.append(pairs["i"].astype(np.int64))
        ss.append(sel[pairs["j"]])
    qi, si = np.concatenate(qs), np.concatenate(ss)
    ok = srank[si] < xrank[qi]
    qi, si = qi[ok], si[ok]
    rel = x[qi] - a[si]
    u = np.clip(np.einsum("ij,ij->i", rel, ab[si]) / np.maximum(np.einsum("ij,ij->i", ab[si], ab[si]), 1e-300), 0, 1)
    dist = np.linalg.norm(rel - u[:, None] * ab[si], axis=1)
    dep = dist / np.maximum(ra[si] + u * (rb[si] - ra[si]), 1e-300)
    keep = dep <= max_depth
    qi, si, dep = qi[keep], si[keep], dep[keep]
    best = np.full(len(x), np.inf)
    np.minimum.at(best, qi, dep)
    # Among the (near-)deepest holders the biggest, then the deepest.
    near = dep <= best[qi] + tie
    qi, si, dep = qi[near], si[near], dep[near]
    pick = np.lexsort((dep, srank[si], qi))
    pick = pick[np.r_[True, qi[pick][1:] != qi[pick][:-1]]] if len(pick) else pick
    depth = np.full(len(x), np.inf)
    owner = np.full(len(x), -1, np.int64)
    depth[qi[pick]] = dep[pick]
    owner[qi[pick]] = sb[si[pick]]
    return depth, owner


def _nearest_bigger(tree: cKDTree, vrank: np.ndarray, q: np.ndarray, qrank: np.ndarray):
    """For each query point the nearest bark vertex of a bigger branch.

    q (Q, 3), qrank (Q,); vrank (N,) rank of the branch of each tree vertex.
    Returns dist (Q,) (inf where none) and vertex index (Q,) (-1 where none).
    """
    dist = np.full(len(q), np.inf)
    index = np.full(len(q), -1, np.int64)
    todo = np.flatnonzero(qrank > 0)  # rank 0 is the biggest: nothing is bigger
    k = 16
    while len(todo):
        kk = min(k, tree.n)
        d, i = tree.query(q[todo], k=kk)
        d, i = d.reshape(len(todo), kk), i.reshape(len(todo), kk)
        ok = vrank[i] < qrank[todo, None]
        hit = ok.any(axis=1)
        first = ok.argmax(axis=1)[hit]
        dist[todo[hit]] = d[hit, first]
        index[todo[hit]] = i[hit, first]
        todo = todo[~hit]
        if kk == tree.n:
            break
        # The own and smaller branches crowd the neighbourhood; widen the search.
        k *= 8
    return dist, index


def recover_hierarchy(positions, triangles, is_leaf, *, root_gap: float = 0.1):
    """Recover a branch hierarchy from a mesh that has none.

    positions (V, 3) float, Y up.  triangles (T, 3) int.  is_leaf (T,) bool.
    root_gap: a branch whose base is farther than ``root_gap * height`` from
    every bigger branch and that close to the ground becomes another root (the
    stems of a bush); ``height`` is the model's Y extent.

    Returns ``branch`` (T,) int64, the branch of each triangle; ``parent``
    (B,) int64, -1 for a root; ``base`` (B, 3) float64, where each branch
    starts; ``axis`` (B, 3) float64, unit PCA direction from base to tip.
    Branch ids are in no particular order (:meth:`PlantModel.from_unordered`
    sorts them).

    1. Bark triangles sharing vertices form one branch (a triangle soup is
       welded by position first).
    2. Each branch's centre line is traced in slices along its surface, which
       gives its radius along its length and its two end points.
    3. Branches are ranked by size (area times thickness).  A branch's base is
       the end lying in or on a bigger branch (or, failing that, its thicker
       end); its parent is the bigger branch holding the base deepest, else
       the bigger branch with the bark vertex nearest to the base.  The
       biggest is the root.
    4. Each leaf (leaf triangles sharing vertices) joins the branch whose
       centre line is nearest, relative to its radius, to one of the leaf's
       corners or edge midpoints.  Without any bark one upright branch at the
       bottom centre owns all the leaves.
    """
    positions = np.asarray(positions, dtype=np.float64)
    triangles = np.asarray(triangles)
    is_leaf = np.asarray(is_leaf)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError(f"positions must have shape (V, 3), got {positions.shape}")
    if not np.isfinite(positions).all():
        raise ValueError("positions contain NaN or infinite values")
    if triangles.ndim != 2 or triangles.shape[1] != 3 or not np.issubdtype(triangles.dtype, np.integer):
        raise ValueError(f"triangles must be integer with shape (T, 3), got {triangles.shape} {triangles.dtype}")
    if len(triangles) == 0:
        raise ValueError("there are no triangles")
    if triangles.min() < 0 or triangles.max() >= len(positions):
        raise ValueError(f"triangle indices must be in [0, {len(positions)}), "
                         f"got [{triangles.min()}, {triangles.max()}]")
    if is_leaf.shape != (len(triangles),) or is_leaf.dtype.kind not in "bui":
        raise ValueError(f"is_leaf must be bool with shape ({len(triangles)},), got {is_leaf.shape} {is_leaf.dtype}")
    if not (np.isfinite(root_gap) and root_gap > 0):
        raise ValueError(f"root_gap must be positive, got {root_gap!r}")
    triangles = triangles.astype(np.int64)
    is_leaf = is_leaf.astype(bool)
    nv = len(positions)
    used_y = positions[np.unique(triangles), 1]
    ground, height = float(used_y.min()), max(float(np.ptp(used_y)), 1e-12)
    branch = np.zeros(len(triangles), np.int64)

    bark_t = np.flatnonzero(~is_leaf)
    if len(bark_t) == 0:
        # No bark to hang leaves on: one upright stem at the bottom centre owns all.
        lo, hi = positions[np.unique(triangles)].min(0), positions[np.unique(triangles)].max(0)
        base = np.array([[(lo[0] + hi[0]) / 2, lo[1], (lo[2] + hi[2]) / 2]])
        return branch, np.array([-1], np.int64), base, np.array([[0.0, 1.0, 0.0]])

    bark_tris = triangles[bark_t]
    label = _components(bark_tris, nv)
    if np.median(np.bincount(label)) <= 2:
        # Unwelded triangle soup (every triangle its own vertices): connect by position.
        # Welded files are not welded again because a branch that continues
        # another (ez-tree's terminal branches) shares a ring of positions with it.
        label = _components(_weld(positions, bark_tris), nv)
    nb = int(label.max()) + 1
    branch[bark_t] = label

    vbranch = np.full(nv, -1, np.int64)
    vbranch[bark_tris] = label[:, None]
    bark_v = np.flatnonzero(vbranch >= 0)
    vb = vbranch[bark_v]
    shape = _branch_shape(positions, bark_tris, label, nb)

    # Branches are ranked by size, area times thickness (about twice the
    # volume): thickness alone fails on ez-tree's oak, whose twigs start
    # thicker than the branch they grow from.  Rank 0 is the biggest; a strict
    # order means parent links cannot form a cycle.
    corner = positions[bark_tris]
    doubled = np.linalg.norm(np.cross(corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0]), axis=1)
    area = np.bincount(label, doubled / 2, nb)
    order = np.lexsort((np.arange(nb), -area * shape["thickness"]))
    rank = np.empty(nb, np.int64)
    rank[order] = np.arange(nb)
    ends = shape["ends"]
    # Depths within 0.2 of the deepest count as a tie (the centre lines are
    # about that exact) and the biggest tied branch wins: of two siblings that
    # start at one point, each holds the other's base as deep as the parent does.
    depth, owner = _containing(ends.reshape(2 * nb, 3), np.r_[rank, rank], shape, rank, tie=0.2)
    depth, owner = depth.reshape(2, nb), owner.reshape(2, nb)

    # The base is the end that sits in or on a bigger branch when only one
    # does; otherwise (the trunk, or both ends touching) the thicker end, and
    # for an untapered tube the lower one: plants grow up.
    inside = np.isfinite(depth)
    r0, r1 = shape["end_radius"]
    tapered = np.abs(r1 - r0) > 0.1 * np.maximum(r0, r1)
    thick_end = np.where(tapered, r1 > r0, ends[1, :, 1] < ends[0, :, 1]).astype(np.int64)
    base_end = np.where(inside[0] != inside[1], inside[1].astype(np.int64), thick_end)
    cols = np.arange(nb)
    base = ends[base_end, cols]
    axis = np.where(base_end[:, None] == 1, -shape["axis"], shape["axis"])
    parent = owner[base_end, cols]

    # A base inside no bigger branch hangs off the nearest bigger bark, or
    # stands alone as another stem when that is far away and it is near the ground.
    tree = cKDTree(positions[bark_v])
    loose = np.flatnonzero((parent < 0) & (rank > 0))
    gap, near = _nearest_bigger(tree, rank[vb], base[loose], rank[loose])
    parent[loose] = np.where(near >= 0, vb[np.maximum(near, 0)], -1)
    lone = (gap > root_gap * height) & (base[loose, 1] - ground < root_gap * height)
    parent[loose[lone]] = -1

    leaf_t = np.flatnonzero(is_leaf)
    if len(leaf_t):
        leaf_tris = triangles[leaf_t]
        leaf_label = _components(leaf_tris, nv)
        # A leaf joins the branch whose centre line is nearest (relative to
        # its radius) to a corner or edge midpoint of the leaf: a leaf card's
        # stem is usually the middle of its bottom edge, on or in the twig.
        corner = positions[leaf_tris]
        samples = np.concatenate([corner, (corner + np.roll(corner, 1, axis=1)) / 2], axis=1).reshape(-1, 3)
        sample_leaf = np.repeat(leaf_label, 6)
        depth, owner = _containing(samples, np.full(len(samples), nb), shape, rank)
        # Leaves off every branch fall back to the nearest bark vertex.
        far = ~np.isfinite(depth)
        d, i = tree.query(samples[far])
        owner[far] = vb[i]
        depth[far] = 1e6 + d  # after every contained sample
        pick = np.lexsort((depth, sample_leaf))
        first = pick[np.r_[True, sample_leaf[pick][1:] != sample_leaf[pick][:-1]]]
        leaf_branch = np.empty(int(leaf_label.max()) + 1, np.int64)
        leaf_branch[sample_leaf[first]] = owner[first]
        branch[leaf_t] = leaf_branch[leaf_label]
    return branch, parent.astype(np.int64), base, axis


# ---- materials -----------------------------------------------------------------

def _flat_texture(rgb) -> np.ndarray:
    """A 4x4 opaque RGBA texture of one colour."""
    tex = np.empty((4, 4, 4), np.uint8)
    tex[..., :3] = np.asarray(rgb, np.uint8)[:3]
    tex[..., 3] = 255
    return tex


def _to_rgba(image) -> np.ndarray:
    """PIL image -> (H, W, 4) uint8; palette transparency becomes alpha."""
    return np.array(image.convert("RGBA"), dtype=np.uint8)


def _strip_map_options(tokens) -> str:
    """The file name of an MTL ``map_*`` statement, without its options (``-bm 0.5`` ...)."""
    if isinstance(tokens, str):
        tokens = tokens.split()
    n_args = {"-blendu": 1, "-blendv": 1, "-bm": 1, "-boost": 1, "-cc": 1, "-clamp": 1, "-imfchan": 1,
              "-mm": 2, "-o": 3, "-s": 3, "-t": 3, "-texres": 1, "-type": 1}
    tokens, i = list(tokens), 0
    while i < len(tokens) and tokens[i].lower() in n_args:
        i += 1 + n_args[tokens[i].lower()]
    return " ".join(tokens[i:]).replace("\\", "/")


def _mtl_texture_names(path: Path) -> dict:
    """Material name -> map_Kd file name, read from the MTL files an OBJ names.

    Only used to word a warning: trimesh drops the name of a texture it cannot load.
    """
    names: dict = {}
    try:
        text = path.read_text(errors="replace")
        for lib in re.findall(r"^\s*mtllib\s+(.+?)\s*$", text, re.MULTILINE):
            current = None
            for line in (path.parent / lib).read_text(errors="replace").splitlines():
                parts = line.split()
                if len(parts) > 1 and parts[0] == "newmtl":
                    current = " ".join(parts[1:])
                elif len(parts) > 1 and parts[0].lower() == "map_kd" and current is not None:
                    names[current] = _strip_map_options(parts[1:])
    except OSError:
        pass
    return names


def _alpha_map(path: Path, mat, shape) -> np.ndarray | None:
    """The MTL ``map_d`` alpha mask of an OBJ material, resized to ``shape`` (H, W).

    trimesh keeps ``map_d`` only as a raw keyword; None when there is none, or
    when it is the colour texture itself (ez-tree's PNGs carry their alpha).
    """
    ref = getattr(mat, "kwargs", {}).get("map_d")
    if not ref:
        return None
    name = _strip_map_options(ref)
    image = getattr(mat, "image", None)
    if image is not None and image.info.get("file_path", "").replace("\\", "/") == name:
        return None
    from PIL import Image

    try:
        with Image.open(path.parent / name) as img:
            has_alpha = img.mode in ("RGBA", "LA", "PA") or "transparency" in img.info
            mask = img.convert("RGBA").getchannel("A") if has_alpha else img.convert("L")
            if mask.size != (shape[1], shape[0]):
                mask = mask.resize((shape[1], shape[0]), Image.BILINEAR)
            return np.asarray(mask, dtype=np.uint8)
    except Exception as err:  # any unreadable image: keep the colour texture's own alpha
        warnings.warn(f"{path}: alpha map {name!r} of material {getattr(mat, 'name', '')!r} could not be "
                      f"loaded ({err}); using the colour texture's alpha", TextureWarning, stacklevel=4)
        return None


def _material_colour(mat, visual):
    """The diffuse colour a material states, RGB uint8, or None."""
    from trimesh.visual.material import PBRMaterial

    colour = None
    if isinstance(mat, PBRMaterial):
        colour = mat.baseColorFactor
    elif mat is not None:
        colour = getattr(mat, "diffuse", None)
    elif visual is not None and getattr(visual, "defined", False):
        colour = visual.main_color
    if colour is None:
        return None
    colour = np.asarray(colour).ravel()[:3]
    if colour.dtype.kind == "f" and colour.max() <= 1.0:
        colour = colour * 255  # a factor in [0, 1] rather than trimesh's usual uint8
    rgb = tuple(int(c) for c in np.clip(np.round(colour), 0, 255))
    return None if rgb in _NO_COLOUR else rgb


def _build_material(mat, visual, names: list, path: Path, mtl_names) -> Material:
    """A :class:`Material` from a trimesh material (or a bare colour visual).

    names: geometry and node names that use the material, for the leaf test.
    mtl_names: callable returning material name -> referenced texture file (OBJ).
    """
    from trimesh.visual.material import PBRMaterial

    name = str(getattr(mat, "name", None) or (names[0] if names else "untextured"))
    image = mat.baseColorTexture if isinstance(mat, PBRMaterial) else getattr(mat, "image", None)
    texture, problem = None, None
    if image is not None:
        try:
            texture = _to_rgba(image)
        except Exception as err:  # a truncated or unsupported image file
            problem = f"its texture could not be decoded ({err})"
    elif mat is None:
        problem = "the mesh has no material" + (" (is its MTL file missing?)" if path.suffix.lower() == ".obj" else "")
    else:
        ref = mtl_names().get(name) if path.suffix.lower() == ".obj" else None
        problem = f"its texture {ref!r} could not be loaded" if ref else "it has no texture image"
    if texture is not None and isinstance(mat, PBRMaterial):
        if mat.baseColorFactor is not None:
            factor = np.asarray(mat.baseColorFactor, float).ravel()[:4]
            factor = factor / 255.0 if factor.max() > 1.0 else factor
            # trimesh writes its default grey as the factor of any untinted
            # material it exports; multiplying that in would darken the texture.
            if tuple(int(round(c * 255)) for c in factor[:3]) not in _NO_COLOUR:
                texture = np.clip(np.round(texture * factor[None, None, : texture.shape[2]]), 0, 255).astype(np.uint8)
        if str(getattr(mat, "alphaMode", None) or "").upper() == "OPAQUE":
            texture[..., 3] = 255  # glTF ignores alpha in opaque mode (it often holds something else)
    if texture is not None:
        mask = _alpha_map(path, mat, texture.shape[:2])
        if mask is not None:
            texture[..., 3] = mask

    by_alpha = texture is not None and float((texture[..., 3] < 128).mean()) >= _LEAF_ALPHA_FRACTION
    by_name = any(_LEAF_NAME.search(n) for n in [name, *names] if n)
    kind = LEAF if by_alpha or by_name else BARK
    if texture is None:
        rgb = _material_colour(mat, visual) or _FALLBACK_RGB[kind]
        warnings.warn(f"{path}: material {name!r}: {problem}; using a flat {KIND_NAMES[kind]} colour {rgb}",
                      TextureWarning, stacklevel=3)
        texture = _flat_texture(rgb)
    return Material(name=name, kind=kind, texture=texture, **_MATERIAL_LOOK[kind])


# ---- loading -------------------------------------------------------------------

SUFFIXES = (".obj", ".gltf", ".glb")


def _load_scene(path: Path):
    import trimesh

    try:
        return trimesh.load(str(path), force="scene", process=False)
    except Exception as err:  # trimesh raises anything from KeyError to struct.error on bad input
        detail = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ModelImportError(f"{path}: not a readable {path.suffix.lstrip('.').upper()} mesh ({detail})") from None


def load_model(path, up: str = "y", scale: float = 1.0) -> PlantModel:
    """Import an OBJ, glTF or GLB plant as a :class:`PlantModel`.

    up: the file's up axis, "x", "y" or "z"; it is rotated onto +Y (a proper
    rotation: for "z", (x, y, z) -> (x, z, -y)).  scale multiplies positions
    (to get metres).  Scene-graph transforms are baked in; all meshes become
    one model with one :class:`Material` per file material, classified as
    LEAF (alpha-cut texture or a leaf-like name) or BARK.  The branch
    hierarchy is recovered from the geometry (:func:`recover_hierarchy`).
    UVs keep trimesh's convention: v up, texture row 0 is the image's top.

    Raises ModelImportError (a ValueError) naming the file when it is missing,
    not a mesh, has no triangles or is corrupt; ValueError for a bad ``up`` or
    ``scale``.  Warns TextureWarning when a texture is missing and a flat
    colour stands in.
    """
    if not isinstance(up, str) or up not in _UP:
        raise ValueError(f"up must be 'x', 'y' or 'z', got {up!r}")
    try:
        scale_f = float(scale)
    except (TypeError, ValueError):
        raise ValueError(f"scale must be a positive finite number, got {scale!r}") from None
    if not (np.isfinite(scale_f) and scale_f > 0):
        raise ValueError(f"scale must be a positive finite number, got {scale!r}")
    path = Path(path)
    if not path.is_file():
        raise ModelImportError(f"{path}: no such file")
    if path.suffix.lower() not in SUFFIXES:
        raise ModelImportError(f"{path}: unsupported file type {path.suffix!r} (expected .obj, .gltf or .glb)")

    import trimesh

    scene = _load_scene(path)
    rot = _UP[up]
    positions, normals, uvs, triangles, tri_material = [], [], [], [], []
    materials, users, keys = [], [], {}
    offset = 0
    for node in scene.graph.nodes_geometry:
        transform, gname = scene.graph[node]
        geom = scene.geometry.get(gname)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue  # point clouds, paths: nothing to render
        v = np.asarray(geom.vertices, np.float64)
        f = np.asarray(geom.faces, np.int64)
        if f.min() < 0 or f.max() >= len(v):
            raise ModelImportError(f"{path}: mesh {gname!r} has faces that index missing vertices")
        if not np.isfinite(v).all():
            raise ModelImportError(f"{path}: mesh {gname!r} has non-finite vertex coordinates")
        try:
            n = np.asarray(geom.vertex_normals, np.float64)
        except Exception:  # degenerate geometry trimesh cannot shade
            n = np.zeros_like(v)
        if n.shape != v.shape:
            n = np.zeros_like(v)
        visual = geom.visual
        uv = getattr(visual, "uv", None)
        uv = np.asarray(uv, np.float64) if uv is not None and len(uv) == len(v) else np.zeros((len(v), 2))
        linear = np.asarray(transform, np.float64)[:3, :3]
        to_world = rot @ linear
        positions.append((v @ to_world.T + rot @ np.asarray(transform, np.float64)[:3, 3]) * scale_f)
        normals.append(n @ (rot @ np.linalg.inv(linear).T).T if abs(np.linalg.det(linear)) > 1e-300 else n)
        uvs.append(uv)
        # A mirroring node turns triangles inside out; swap two corners back.
        triangles.append((f[:, [0, 2, 1]] if np.linalg.det(linear) < 0 else f) + offset)
        offset += len(v)
        mat = getattr(visual, "material", None)
        key = id(mat) if mat is not None else ("colour", gname)
        if key not in keys:
            keys[key] = len(materials)
            materials.append((mat, visual))
            users.append([])
        # trimesh names an OBJ's only mesh after the file, which says nothing
        # about what the mesh is ("leafless_oak.obj" is not a leaf).
        users[keys[key]] += [n for n in (str(gname), str(node)) if n != path.name]
        tri_material.append(np.full(len(f), keys[key], np.int64))
    if not triangles:
        raise ModelImportError(f"{path}: no triangles found (empty, not a mesh, or only points/lines)")
    if len(materials) > 256:
        raise ModelImportError(f"{path}: {len(materials)} materials, at most 256 are supported")

    positions = np.concatenate(positions)
    if not np.isfinite(positions).all():
        raise ModelImportError(f"{path}: transforms produce non-finite vertex coordinates")
    normals = np.concatenate(normals)
    length = np.linalg.norm(normals, axis=1)
    # Vertices trimesh could not shade (isolated, degenerate faces) point up.
    normals = np.where(length[:, None] > 1e-12, normals / np.maximum(length, 1e-300)[:, None], [0.0, 1.0, 0.0])
    triangles = np.concatenate(triangles)
    tri_material = np.concatenate(tri_material)

    mtl_cache: dict = {}

    def mtl_names():
        if "names" not in mtl_cache:
            mtl_cache["names"] = _mtl_texture_names(path)
        return mtl_cache["names"]

    built = []
    for (mat, visual), names in zip(materials, users):  # a loop, not a comprehension: warning stack levels
        built.append(_build_material(mat, visual, names, path, mtl_names))
    is_leaf = np.array([m.kind == LEAF for m in built])[tri_material]
    branch, parent, base, axis = recover_hierarchy(positions, triangles, is_leaf)
    return PlantModel.from_unordered(
        branch=branch, parent=parent, base=base, axis=axis,
        positions=positions, normals=normals, uvs=np.concatenate(uvs), triangles=triangles,
        material=tri_material, materials=built, name=path.stem,
        meta={"source": str(path), "up": up, "scale": scale_f, "importer": "trimesh"},
    )
