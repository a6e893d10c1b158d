"""Trace each bark tube's centre line: its axis, radius along its length and ends.

Shapes: V vertices, M bark triangles, nb branches, N welded bark vertices,
K non-empty slices, S centre-line points.
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse.csgraph import dijkstra


def _bincount3(idx: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Per-group sums of (N, 3) values -> (n, 3)."""
    return np.stack([np.bincount(idx, values[:, j], n) for j in range(3)], 1)


def _weld_within_branches(positions: np.ndarray, tris: np.ndarray, label: np.ndarray):
    """Merge coincident vertices of the same branch.

    positions (V, 3); tris (M, 3); label (M,).  Returns the welded points
    p (N, 3), their branch b (N,), tris (M, 3) re-indexed into p, and the
    size of the bark's bounding box (> 0).
    """
    nv = len(positions)
    vbranch = np.full(nv, -1, np.int64)
    vbranch[tris] = label[:, None]
    used = np.flatnonzero(vbranch >= 0)
    scale = max(float(np.ptp(positions[used], axis=0).max()), 1e-12)
    key = np.column_stack([vbranch[used], np.round(positions[used] / (1e-7 * scale)).astype(np.int64)])
    _, rep, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    local = np.full(nv, -1, np.int64)
    local[used] = inverse.ravel()
    return positions[used[rep]], vbranch[used[rep]], local[tris], scale


def _principal_axes(p: np.ndarray, b: np.ndarray, nb: int):
    """PCA of each branch's points.

    Returns count (nb,) float; spread (nb, 3) covariance eigenvalues times
    count, ascending; axis (nb, 3) unit, unoriented; t (N,) each point's
    position along its branch's axis from the branch's lowest point; extent
    (nb,) the largest such t.
    """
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
    return count, spread, axis, t, extent


def _surface_distance(p: np.ndarray, tris: np.ndarray, seeds: np.ndarray, scale: float) -> np.ndarray:
    """(N,) geodesic distance along the mesh edges from the nearest seed point (0 where unreachable)."""
    edges = np.sort(np.concatenate([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]]), axis=1)
    edges = np.unique(edges, axis=0)  # a shared edge listed twice would sum to double length
    w = np.linalg.norm(p[edges[:, 0]] - p[edges[:, 1]], axis=1) + 1e-9 * scale  # 0 would drop the edge
    graph = sparse.coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(len(p), len(p))).tocsr()
    s = dijkstra(graph, directed=False, indices=seeds, min_only=True)
    return np.where(np.isfinite(s), s, 0.0)


def _slices(p: np.ndarray, b: np.ndarray, s: np.ndarray, length: np.ndarray, slices: int):
    """Cut each branch into ``slices`` equal steps of surface distance ``s``.

    Returns keep (K,) the ids ``branch * slices + step`` of the slices that
    hold points, in order; kcount (K,) float their point counts; kc (K, 3)
    their centroids; k_of_v (N,) the slice (index into keep) of each point.
    """
    nb = len(length)
    g = b * slices + np.minimum((s / np.maximum(length[b], 1e-12) * slices).astype(np.int64), slices - 1)
    n = nb * slices
    gcount = np.bincount(g, minlength=n).astype(float)
    keep = np.flatnonzero(gcount > 0)  # slices without vertices drop out
    kcount = gcount[keep]
    kc = _bincount3(g, p, n)[keep] / kcount[:, None]
    slot = np.full(n, -1, np.int64)
    slot[keep] = np.arange(len(keep))
    return keep, kcount, kc, slot[g]


def _normal_line_centres(p, tris, k_of_v, kcount, centroid) -> np.ndarray:
    """(K, 3) least-squares meeting point of the normal lines of each slice's points.

    A slice's centre is where its vertices' normal lines meet, not its
    centroid: a slice boundary often cuts a ring in two, and half a ring has
    its centroid well off the centre line.  Normals come from the welded
    faces; their sign does not matter for a line.
    """
    fn = np.cross(p[tris[:, 1]] - p[tris[:, 0]], p[tris[:, 2]] - p[tris[:, 0]])
    vn = np.zeros_like(p)
    for c in range(3):
        np.add.at(vn, tris[:, c], fn)
    vn /= np.maximum(np.linalg.norm(vn, axis=1), 1e-300)[:, None]
    proj = np.eye(3) - vn[:, :, None] * vn[:, None, :]  # (N, 3, 3) onto the plane across each normal
    k = len(kcount)
    m = np.stack([np.bincount(k_of_v, proj[:, i, j], k) for i in range(3) for j in range(3)], 1)
    m = m.reshape(-1, 3, 3)
    rhs = np.stack([np.bincount(k_of_v, (proj[:, i] * p).sum(1), k) for i in range(3)], 1)
    eps = 1e-6 * kcount  # pins whatever the normals leave free (one vertex, a flat piece) to the centroid
    return np.linalg.solve(m + eps[:, None, None] * np.eye(3), (rhs + eps[:, None] * centroid)[..., None])[..., 0]


def _tangents(kc: np.ndarray, kb: np.ndarray, fallback: np.ndarray, scale: float) -> np.ndarray:
    """(K, 3) local direction of the centre line, from the neighbouring slice centres.

    kb (K,) each slice's branch; fallback (K, 3) the direction where a slice
    has no neighbour to go by.
    """
    idx = np.arange(len(kc))
    prev = np.where(np.r_[False, kb[1:] == kb[:-1]], idx - 1, idx)
    nxt = np.where(np.r_[kb[1:] == kb[:-1], False], idx + 1, idx)
    tangent = kc[nxt] - kc[prev]
    tlen = np.linalg.norm(tangent, axis=1)
    return np.where(tlen[:, None] > 1e-12 * scale, tangent / np.maximum(tlen, 1e-300)[:, None], fallback)


def _branch_shape(positions: np.ndarray, tris: np.ndarray, label: np.ndarray, nb: int, slices: int = 16):
    """Axis, thickness, ends and centre line of each branch.

    positions (V, 3); tris (M, 3) bark triangles; label (M,) their branch in [0, nb).
    Returns a dict: axis (nb, 3) unit, unoriented (PCA); thickness (nb,) mean
    distance of the vertices to the branch's centre line; length (nb,) along
    the surface; ends (2, nb, 3) the two end points on the centre line;
    end_radius (2, nb); and the centre line as points sk_points (S, 3) with
    radius sk_radius (S,) and branch sk_branch (S,), in order along each branch.
    """
    # Seam duplicates would bias ring centroids (ez-tree twigs have 3 segments
    # plus a duplicate) and cut the surface open for the geodesic distances below.
    p, b, tris, scale = _weld_within_branches(positions, tris, label)
    count, spread, axis, t, extent = _principal_axes(p, b, nb)

    # Slices are cut by distance along the surface from one end, not along the
    # PCA axis: ez-tree's gnarly branches curve so much that axis slices cut
    # across several rings and make thin branches look thick.  The seed is a
    # thin band at one end of the PCA axis, as wide as a rough radius.
    rough = np.sqrt(np.maximum(spread[:, :2].sum(1), 0) / count)
    seeds = np.flatnonzero(t <= np.minimum(0.5 * rough, 0.1 * extent)[b])
    s = _surface_distance(p, tris, seeds, scale)
    length = np.zeros(nb)
    np.maximum.at(length, b, s)

    keep, kcount, kc, k_of_v = _slices(p, b, s, length, slices)
    kb = keep // slices
    kc = _normal_line_centres(p, tris, k_of_v, kcount, kc)
    tangent = _tangents(kc, kb, axis[kb], scale)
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
