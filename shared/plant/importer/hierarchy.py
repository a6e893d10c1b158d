"""Recover a branch hierarchy (branches, parents, bases, axes) from a mesh that has none.

Shapes: V vertices, T triangles, B branches.
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from shared.plant.importer.centre_lines import _branch_shape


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


def _check_inputs(positions, triangles, is_leaf, root_gap):
    """The arrays as float64 (V, 3), int64 (T, 3) and bool (T,); ValueError naming any bad one."""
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
    return positions, triangles.astype(np.int64), is_leaf.astype(bool)


def _bark_branches(positions: np.ndarray, bark_tris: np.ndarray) -> np.ndarray:
    """(M,) branch label 0..nb-1 of each bark triangle: its connected bark tube."""
    label = _components(bark_tris, len(positions))
    if np.median(np.bincount(label)) <= 2:
        # Unwelded triangle soup (every triangle its own vertices): connect by position.
        # Welded files are not welded again because a branch that continues
        # another (ez-tree's terminal branches) shares a ring of positions with it.
        label = _components(_weld(positions, bark_tris), len(positions))
    return label


def _size_rank(positions: np.ndarray, bark_tris: np.ndarray, label: np.ndarray, thickness: np.ndarray) -> np.ndarray:
    """(nb,) rank of each branch by size, 0 for the biggest, all distinct.

    Size is area times thickness (about twice the volume): thickness alone
    fails on ez-tree's oak, whose twigs start thicker than the branch they
    grow from.  A strict order means parent links cannot form a cycle.
    """
    nb = len(thickness)
    corner = positions[bark_tris]
    doubled = np.linalg.norm(np.cross(corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0]), axis=1)
    area = np.bincount(label, doubled / 2, nb)
    order = np.lexsort((np.arange(nb), -area * thickness))
    rank = np.empty(nb, np.int64)
    rank[order] = np.arange(nb)
    return rank


def _bases(shape: dict, rank: np.ndarray):
    """Base (nb, 3), axis (nb, 3) from base to tip, and parent (nb,) (-1: inside no bigger branch)."""
    nb = len(rank)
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
    return base, axis, owner[base_end, cols]


def _hang_loose(parent, base, rank, tree: cKDTree, vb, ground: float, gap_limit: float) -> np.ndarray:
    """``parent`` with each loose base (inside no bigger branch) hung off the nearest bigger bark.

    tree holds the bark vertices and vb (N,) their branches.  A loose base
    farther than ``gap_limit`` from any bigger bark and that close to the
    ground stands alone as another stem (parent -1).
    """
    parent = parent.copy()
    loose = np.flatnonzero((parent < 0) & (rank > 0))
    gap, near = _nearest_bigger(tree, rank[vb], base[loose], rank[loose])
    parent[loose] = np.where(near >= 0, vb[np.maximum(near, 0)], -1)
    lone = (gap > gap_limit) & (base[loose, 1] - ground < gap_limit)
    parent[loose[lone]] = -1
    return parent


def _leaf_branches(positions, leaf_tris, shape: dict, rank, tree: cKDTree, vb) -> np.ndarray:
    """(L,) branch of each leaf triangle: the branch its leaf's stem sits on.

    A leaf joins the branch whose centre line is nearest (relative to its
    radius) to a corner or edge midpoint of the leaf: a leaf card's stem is
    usually the middle of its bottom edge, on or in the twig.
    """
    leaf_label = _components(leaf_tris, len(positions))
    corner = positions[leaf_tris]
    samples = np.concatenate([corner, (corner + np.roll(corner, 1, axis=1)) / 2], axis=1).reshape(-1, 3)
    sample_leaf = np.repeat(leaf_label, 6)
    depth, owner = _containing(samples, np.full(len(samples), len(rank)), shape, rank)
    # Leaves off every branch fall back to the nearest bark vertex.
    far = ~np.isfinite(depth)
    d, i = tree.query(samples[far])
    owner[far] = vb[i]
    depth[far] = 1e6 + d  # after every contained sample
    pick = np.lexsort((depth, sample_leaf))
    first = pick[np.r_[True, sample_leaf[pick][1:] != sample_leaf[pick][:-1]]]
    leaf_branch = np.empty(int(leaf_label.max()) + 1, np.int64)
    leaf_branch[sample_leaf[first]] = owner[first]
    return leaf_branch[leaf_label]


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
    positions, triangles, is_leaf = _check_inputs(positions, triangles, is_leaf, root_gap)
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
    label = _bark_branches(positions, bark_tris)
    nb = int(label.max()) + 1
    branch[bark_t] = label
    vbranch = np.full(nv, -1, np.int64)
    vbranch[bark_tris] = label[:, None]
    bark_v = np.flatnonzero(vbranch >= 0)
    vb = vbranch[bark_v]
    shape = _branch_shape(positions, bark_tris, label, nb)
    rank = _size_rank(positions, bark_tris, label, shape["thickness"])
    base, axis, parent = _bases(shape, rank)
    tree = cKDTree(positions[bark_v])
    parent = _hang_loose(parent, base, rank, tree, vb, ground, root_gap * height)

    leaf_t = np.flatnonzero(is_leaf)
    if len(leaf_t):
        branch[leaf_t] = _leaf_branches(positions, triangles[leaf_t], shape, rank, tree, vb)
    return branch, parent.astype(np.int64), base, axis
