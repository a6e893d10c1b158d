"""Every triangle on its best plane (pure numpy).

A cluster is represented by 1, 2 or 3 planes; each of its triangles is baked
on exactly one of them, the plane that represents it with the least error.
The error of triangle t (area A, unit normal n, centroid c, in a connected
piece of size L: a leaf, or a branch's bark) on plane p (normal m, offset o) is
the part of its picture a viewer from all around sees wrong, as a fraction of A:

    A * [(1 - |n . m|) + pi * |m . c - o| / L]

the first term the area that projecting onto a tilted plane takes away (and a
plane that sees t edge-on shows none of it; for bark, |a . m| with a the
branch's axis: a cylinder keeps its width on any plane that holds its axis),
the second the area moved out of
place by the depth offset (perimeter ~ 4L times the offset's mean sideways
shift, pi/4 of it, over the area). The second term is not capped at 1 (all of
the area) although a lone leaf cannot lose more: in a crown a leaf moved far
lands on another's place, and the capped form measured worse (IoU 0.75 against
0.77 on the ez-tree oak at 64 quads).
This is Decoret's epsilon-validity made into a measure: a triangle close to a
plane and parallel to it costs nothing. A cluster's error is the sum.

Which option each cluster takes is a budget question: :func:`allocate` starts
every cluster on its best single plane and spends the remaining quads where
the error falls most per quad. A plane that receives no triangle is dropped,
so its quad goes back to the budget.

Shapes: T triangles, P planes.
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass
from functools import cached_property

import numpy as np


@dataclass
class PlaneFit:
    """Planes of one cluster and which triangle each plane bakes.

    normals (P, 3) unit; offsets (P,) so that plane p is normals[p] . x = offsets[p];
    owner (t,) plane index of each of the cluster's triangles; errors (t,) each
    triangle's area * epsilon on its plane; error: their sum.
    """

    normals: np.ndarray
    offsets: np.ndarray
    owner: np.ndarray
    errors: np.ndarray
    error: float

    @property
    def n_planes(self) -> int:
        return len(self.normals)


@dataclass
class Triangles:
    """What the plane error needs of T triangles: area (T,), unit normal (T, 3),
    centroid (T, 3), size (T,) of the connected piece each belongs to, and
    axis (T, 3): for bark, its branch's axis, zero for leaves."""

    area: np.ndarray
    normal: np.ndarray
    centroid: np.ndarray
    size: np.ndarray
    axis: np.ndarray

    def __getitem__(self, idx) -> "Triangles":
        return Triangles(self.area[idx], self.normal[idx], self.centroid[idx], self.size[idx], self.axis[idx])

    def __len__(self) -> int:
        return len(self.area)

    # Derived once per set: the k-planes loop asks for them on every step.
    @cached_property
    def leaf(self) -> np.ndarray:
        """(T,) float, 1 for a leaf, 0 for bark."""
        return (~np.any(self.axis != 0, axis=1)).astype(np.float64)

    @cached_property
    def direction(self) -> np.ndarray:
        """(T, 3) what the tilt measures a plane against: a leaf's normal, the bark's axis."""
        return np.where(self.leaf[:, None] > 0, self.normal, self.axis)

    @cached_property
    def depth_weight(self) -> np.ndarray:
        """(T,) the depth term's factor: pi * area / size."""
        return np.pi * self.area / self.size

    @cached_property
    def moment_features(self) -> tuple[np.ndarray, np.ndarray]:
        """(reference point (3,), (T, 10) area-weighted 1, x, upper x x^T of the centroids about it)."""
        ref = self.centroid.mean(0)  # moments about a point inside: no cancellation in the covariance
        x = self.centroid - ref
        iu, ju = np.triu_indices(3)
        feats = np.hstack([np.ones((len(x), 1)), x, x[:, iu] * x[:, ju]]) * (self.area + 1e-30)[:, None]
        return ref, np.ascontiguousarray(feats.T).T  # column-major: :func:`_refit` sums column by column


def triangle_areas(vertices: np.ndarray) -> np.ndarray:
    """(T,) areas of (T, 3, 3) triangle vertices."""
    v = np.asarray(vertices, np.float64)
    if v.ndim != 3 or v.shape[1:] != (3, 3):
        raise ValueError(f"vertices must be (T, 3, 3), got {v.shape}")
    return 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1)


def triangles_of(vertices: np.ndarray, groups: np.ndarray, axis: np.ndarray | None = None) -> Triangles:
    """:class:`Triangles` of (T, 3, 3) vertices with (T,) connected-piece ids and (T, 3)
    branch axes (zero rows for leaves; None: all leaves)."""
    v = np.asarray(vertices, np.float64)
    area = triangle_areas(v)
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-30)[:, None]
    piece = np.bincount(groups, weights=area)
    a = np.zeros_like(n) if axis is None else np.asarray(axis, np.float64)
    a = a / np.maximum(np.linalg.norm(a, axis=1), 1e-30)[:, None]
    return Triangles(area, n, v.mean(axis=1), np.sqrt(np.maximum(piece[groups], 1e-30)), a)


def plane_errors(tris: Triangles, normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(T, P) error of each triangle on each plane (P, 3), (P,), as the module docstring defines it."""
    # A leaf wants a plane parallel to it; bark (a cylinder) one that holds its branch's
    # axis, where the projection keeps the branch's full width whatever way its facets face.
    # Both as one product: tilt = | |d . m| - leaf | with d the leaf's normal or the bark's axis.
    tilt = np.abs(tris.direction @ normals.T)
    tilt -= tris.leaf[:, None]
    np.abs(tilt, out=tilt)
    tilt *= tris.area[:, None]
    depth = tris.centroid @ normals.T
    depth -= np.asarray(offsets)[None]
    np.abs(depth, out=depth)
    depth *= tris.depth_weight[:, None]
    tilt += depth
    return tilt


_CHUNK = 1 << 16  # (triangles x planes) per block: many planes over a whole plant stay in cache


def assign_planes(tris: Triangles, normals, offsets) -> PlaneFit:
    """Every triangle on its plane of least error among (P, 3) ``normals``, (P,) ``offsets``."""
    rows = max(1, _CHUNK // max(len(normals), 1))
    owner = np.empty(len(tris), np.int64)
    err = np.empty(len(tris))
    for a in range(0, len(tris), rows):
        e = plane_errors(tris if rows >= len(tris) else tris[a:a + rows], normals, offsets)
        owner[a:a + rows] = np.argmin(e, axis=1)
        err[a:a + rows] = e[np.arange(len(e)), owner[a:a + rows]]
    return PlaneFit(normals, offsets, owner, err, float(err.sum()))


def _refit(tris: Triangles, fit: PlaneFit) -> tuple[np.ndarray, np.ndarray]:
    """Each plane moved to the area-weighted least-squares plane of the triangle centroids it owns."""
    normals, offsets = fit.normals.copy(), fit.offsets.copy()
    n_planes = fit.n_planes
    ref, feats = tris.moment_features
    iu, ju = np.triu_indices(3)
    moments = np.stack([np.bincount(fit.owner, weights=f, minlength=n_planes) for f in feats.T], 1)  # (P, 10)
    ok = np.bincount(fit.owner, minlength=n_planes) >= 3
    if not ok.any():
        return normals, offsets
    total, mu = moments[ok, 0], moments[ok, 1:4] / moments[ok, :1]
    second = np.zeros((int(ok.sum()), 3, 3))
    second[:, iu, ju] = moments[ok, 4:]
    second[:, ju, iu] = moments[ok, 4:]
    cov = second - total[:, None, None] * mu[:, :, None] * mu[:, None, :]
    n = np.linalg.eigh(cov)[1][:, :, 0]
    # Keep the side: the quad's front stays where it was.
    n *= np.where((n * normals[ok]).sum(1) < 0, -1.0, 1.0)[:, None]
    normals[ok], offsets[ok] = n, (n * (mu + ref)).sum(1)
    return normals, offsets


def fit_planes(tris: Triangles, normals: np.ndarray, offsets: np.ndarray, iterations: int = 2) -> PlaneFit:
    """Assign every triangle to its best plane, then move the planes to their triangles
    (k-planes), keeping a step only when it lowers the error; planes left empty are dropped."""
    if len(tris) == 0:
        raise ValueError("fit_planes needs at least one triangle")
    fit = assign_planes(tris, np.asarray(normals, np.float64), np.asarray(offsets, np.float64))
    for _ in range(iterations):
        better = assign_planes(tris, *_refit(tris, fit))
        if better.error >= fit.error:
            break
        fit = better
    return drop_empty_planes(fit)


def drop_empty_planes(fit: PlaneFit) -> PlaneFit:
    """``fit`` without the planes no triangle chose (owners renumbered, order kept)."""
    used = np.unique(fit.owner)
    if len(used) == fit.n_planes:
        return fit
    remap = np.full(fit.n_planes, -1)
    remap[used] = np.arange(len(used))
    return PlaneFit(fit.normals[used], fit.offsets[used], remap[fit.owner], fit.errors, fit.error)


def cluster_options(tris: Triangles, box, max_planes: int = 3) -> list[PlaneFit]:
    """The cluster on 1, 2 and 3 planes through its box's centre, normal to its thinnest
    axes first (box: shared.cloud.boxes.OrientedBox, axes by decreasing extent)."""
    if not 1 <= max_planes <= 3:
        raise ValueError(f"max_planes {max_planes!r} must be 1, 2 or 3")
    axes = box.axes[::-1]  # thinnest first: the one-plane option is the flat box's mid-plane
    out = []
    for k in range(1, max_planes + 1):
        fit = fit_planes(tris, axes[:k], axes[:k] @ box.center)
        if out and fit.n_planes <= out[-1].n_planes:
            continue  # an emptied plane: this option is no better use of the budget
        out.append(fit)
    return out


def allocate(options: list[list[PlaneFit]], budget: int) -> list[int]:
    """Which option each cluster takes: every cluster starts on its first (fewest planes)
    and the quads left in ``budget`` go where the error falls most per quad.

    Returns one option index per cluster. Ties are broken by cluster order (deterministic).
    """
    if budget < len(options):
        raise ValueError(f"budget {budget!r} is below the {len(options)} clusters' one plane each")
    choice = [0] * len(options)
    used = sum(opts[0].n_planes for opts in options)
    heap = []

    def push(c):
        cur = options[c][choice[c]]
        for j in range(choice[c] + 1, len(options[c])):
            nxt = options[c][j]
            gain = (cur.error - nxt.error) / (nxt.n_planes - cur.n_planes)
            if gain > 0:
                heapq.heappush(heap, (-gain, c, choice[c], j))

    for c in range(len(options)):
        push(c)
    while heap:
        _, c, src, j = heapq.heappop(heap)
        extra = options[c][j].n_planes - options[c][src].n_planes
        if choice[c] != src or used + extra > budget:
            continue  # stale (the cluster moved on), or too dear: a smaller step may still fit
        choice[c] = j
        used += extra
        push(c)
    return choice


def leaf_groups(triangles: np.ndarray, n_vertices: int) -> np.ndarray:
    """(T,) id of the connected piece (shared vertices) each of the (T, 3) triangles belongs to."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    t = np.asarray(triangles, np.int64)
    rows = np.repeat(np.arange(len(t)), 3)
    graph = coo_matrix((np.ones(rows.size), (rows, t.ravel())), shape=(len(t), n_vertices)).tocsr()
    # Triangles are linked through the vertices they share: a bipartite graph's components.
    _, labels = connected_components(graph @ graph.T, directed=False)
    return labels


def turn_onto_planes(vertices: np.ndarray, groups: np.ndarray, plane_normals: np.ndarray,
                     grow: float | np.ndarray = 1.0) -> np.ndarray:
    """(T, 3, 3) vertices with every group (a leaf) turned about its centroid until it lies
    parallel to its triangles' plane (plane_normals (T, 3), one per triangle, equal within a group).

    Orthographic projection on a plane shrinks a leaf tilted by phi to cos(phi) of its
    area, so seen from all around the flattened cloud covers less than the plant;
    a leaf turned parallel keeps its whole area, and its centre stays where it was.
    ``grow`` (a number, or (T, 1, 1) per triangle) scales each leaf about its centre: leaves at many depths fill each other's
    gaps when seen obliquely, leaves on one plane cannot, and slightly larger leaves
    make up for it.
    """
    v = np.asarray(vertices, np.float64)
    n_groups = int(groups.max()) + 1 if len(groups) else 0
    area_n = 0.5 * np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])  # (T, 3) area-weighted normals
    area = np.linalg.norm(area_n, axis=1)
    sums = np.zeros((n_groups, 3))
    np.add.at(sums, groups, area_n)
    weights = np.bincount(groups, weights=area, minlength=n_groups)
    cents = np.zeros((n_groups, 3))
    np.add.at(cents, groups, v.mean(axis=1) * area[:, None])
    cents /= np.maximum(weights, 1e-30)[:, None]
    n = sums / np.maximum(np.linalg.norm(sums, axis=1), 1e-30)[:, None]
    target = np.zeros((n_groups, 3))
    target[groups] = plane_normals  # one plane per group: the caller keeps groups on one plane
    target *= np.where((n * target).sum(1) < 0, -1.0, 1.0)[:, None]
    k = np.cross(n, target)
    s = np.linalg.norm(k, axis=1)
    c = (n * target).sum(1)
    k = k / np.maximum(s, 1e-30)[:, None]
    q = v - cents[groups][:, None]
    kg, sg, cg = k[groups][:, None], s[groups][:, None, None], c[groups][:, None, None]
    turned = q * cg + np.cross(kg, q) * sg + kg * (q * kg).sum(-1, keepdims=True) * (1 - cg)
    return turned * grow + cents[groups][:, None]
