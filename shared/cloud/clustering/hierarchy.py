"""Clusters from the model's branch hierarchy: one branching level covered by sub-tree clusters."""
from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from shared.cloud.clustering.base import Clusterer
from shared.cloud.clustering.kmeans import _kmeans_pp, _lloyd
from shared.cloud.clustering.points import _triangle_corners
from shared.plant.model import PlantModel


@dataclass
class _Branches:
    """Per-branch triangle ranges and sub-tree geometry of a model with B branches.

    A branch's own triangles are ``[own_start, own_stop)``, its whole sub-tree
    ``[own_start, sub_stop)`` (a model's triangles are in depth-first branch order).
    """

    parent: np.ndarray     # (B,) int64, -1 for a root
    level: np.ndarray      # (B,) int64
    own_start: np.ndarray  # (B,) first triangle
    own_stop: np.ndarray   # (B,)
    sub_stop: np.ndarray   # (B,)
    own_n: np.ndarray      # (B,) own triangle count
    sub_n: np.ndarray      # (B,) sub-tree triangle count
    extent: np.ndarray     # (B,) sub-tree bounding-box diagonal, 0 for an empty one
    centroid: np.ndarray   # (B, 3) mean sub-tree triangle centroid
    children: list         # per branch, its children with a non-empty sub-tree


def _branches(model: PlantModel) -> _Branches:
    nb = model.n_branches
    ids = np.arange(nb)
    parent = model.parent.astype(np.int64)
    level = model.level.astype(np.int64)
    own_start = np.searchsorted(model.branch, ids, side="left")
    own_stop = np.searchsorted(model.branch, ids + 1, side="left")
    sub_stop = np.searchsorted(model.branch, model.subtree_end, side="left")
    own_n = own_stop - own_start
    sub_n = sub_stop - own_start

    # Per-branch sub-tree bounding boxes and centroid sums, bottom-up by level.
    a, b, c = _triangle_corners(model)
    tri_lo = np.minimum(np.minimum(a, b), c)
    tri_hi = np.maximum(np.maximum(a, b), c)
    tri_c = (a + b + c) / 3.0
    lo = np.full((nb, 3), np.inf)
    hi = np.full((nb, 3), -np.inf)
    csum = np.zeros((nb, 3))
    has = own_n > 0
    starts = own_start[has]
    lo[has] = np.minimum.reduceat(tri_lo, starts, axis=0)
    hi[has] = np.maximum.reduceat(tri_hi, starts, axis=0)
    csum[has] = np.add.reduceat(tri_c, starts, axis=0)
    for lv in range(int(level.max()), 0, -1):
        kids = np.flatnonzero(level == lv)
        np.minimum.at(lo, parent[kids], lo[kids])
        np.maximum.at(hi, parent[kids], hi[kids])
        np.add.at(csum, parent[kids], csum[kids])
    extent = np.where(sub_n > 0, np.linalg.norm(np.where(sub_n[:, None] > 0, hi - lo, 0.0), axis=1), 0.0)
    centroid = csum / np.maximum(sub_n, 1)[:, None]
    children = [[] for _ in range(nb)]
    for b in ids[parent >= 0]:
        if sub_n[b] > 0:
            children[parent[b]].append(int(b))
    return _Branches(parent, level, own_start, own_stop, sub_stop, own_n, sub_n, extent, centroid, children)


def _closest_level(br: _Branches, target: int) -> tuple[int, list[int]]:
    """The level whose cluster count is closest to ``target`` (the lower on a tie), and every level's count."""
    level, own_n, sub_n = br.level, br.own_n, br.sub_n
    counts = [int(((level < lv) & (own_n > 0)).sum() + ((level == lv) & (sub_n > 0)).sum())
              for lv in range(int(level.max()) + 1)]
    return int(np.argmin([abs(c - target) for c in counts])), counts


def _split_largest(br: _Branches, own: list[int], subs: list[int], target: int) -> tuple[list[int], set[int], int]:
    """Too few clusters: split the largest sub-trees into own triangles plus child sub-trees.

    Returns the branches clustered by their own triangles, those clustered
    by sub-tree, and the cluster count.
    """
    own = list(own)
    count = len(own) + len(subs)
    heap = [(-br.extent[b], b) for b in subs]
    heapq.heapify(heap)
    subset = set(subs)
    while count < target and heap:
        _, b = heapq.heappop(heap)
        parts = ([b] if br.own_n[b] > 0 else [], br.children[b])
        if not parts[1]:
            continue  # no sub-branches: cannot be split
        if len(parts[0]) + len(parts[1]) < 2:  # one child, no own triangles: same triangles
            subset.discard(b)
            subset.add(parts[1][0])
            heapq.heappush(heap, (-br.extent[parts[1][0]], parts[1][0]))
            continue
        subset.discard(b)
        own.extend(parts[0])
        for ch in parts[1]:
            subset.add(ch)
            heapq.heappush(heap, (-br.extent[ch], ch))
        count += len(parts[0]) + len(parts[1]) - 1
    return own, subset, count


def _group_siblings(br: _Branches, subset: set[int], count: int, target: int,
                    rng: np.random.Generator) -> list[tuple[int, ...]]:
    """The sub-tree clusters as groups of branches; too many: sibling sub-trees grouped spatially."""
    groups: list[tuple[int, ...]] = [(b,) for b in sorted(subset)]
    if count <= target:
        return groups
    by_parent: dict[int, list[int]] = {}
    for b in sorted(subset):
        by_parent.setdefault(int(br.parent[b]), []).append(b)
    sets = [v for _, v in sorted(by_parent.items()) if len(v) >= 2]
    spare = np.array([len(v) - 1 for v in sets], dtype=np.int64)
    reduce = min(count - target, int(spare.sum()))
    cut = np.zeros(len(sets), dtype=np.int64)
    if reduce > 0:
        share = reduce * spare / spare.sum()
        cut = np.floor(share).astype(np.int64)
        rest = reduce - int(cut.sum())
        order = np.lexsort((np.arange(len(sets)), -(share - cut)))
        cut[order[:rest]] += 1
    grouped = {b for v, c in zip(sets, cut) if c > 0 for b in v}
    groups = [(b,) for b in sorted(subset) if b not in grouped]
    for v, c in zip(sets, cut):
        if c <= 0:
            continue
        pts = br.centroid[v]
        kk = len(v) - int(c)
        cen = _kmeans_pp(pts, kk, rng)
        cen, lab = _lloyd(pts, cen, 100, 0.0)
        for g in np.unique(lab):
            groups.append(tuple(int(v[i]) for i in np.flatnonzero(lab == g)))
    return groups


def _label_triangles(br: _Branches, clusters: list, n_triangles: int) -> np.ndarray:
    """(T,) label of each triangle: the index of its cluster, a (branches, is sub-tree) pair."""
    tri_labels = np.full(n_triangles, -1, dtype=np.int64)
    # The chosen own ranges and sub-trees are disjoint and cover every triangle.
    for lab, (bs, sub) in enumerate(clusters):
        for b in bs:
            stop = br.sub_stop[b] if sub else br.own_stop[b]
            tri_labels[br.own_start[b]:stop] = lab
    if np.any(tri_labels < 0):  # cannot happen for a valid model; keep every triangle labelled
        raise RuntimeError("hierarchy clustering left triangles unlabelled")
    return tri_labels


class HierarchyClustering(Clusterer):
    """Clusters from the model's branch hierarchy (paper sec. 2, Fig. 1d).

    "In dependence to the desired total number of billboards a branching level is
    determined which is completely covered by a set of billboards including all
    subbranches."  For a level ``L`` the clusters are

    * each branch of level ``L`` with its whole sub-tree (all sub-branches and
      leaves) -- a contiguous triangle range;
    * each branch of a level ``< L`` with its own triangles only (its bark and the
      leaves attached directly to it), elongated along the branch axis.

    Empty ranges make no cluster.  ``level_`` is the level whose cluster count is
    closest to ``n_clusters`` (the lower level on a tie).  The count is then refined:

    * too few: the sub-tree cluster with the largest extent (bounding-box diagonal)
      is replaced by its branch's own triangles plus one sub-tree cluster per child,
      repeatedly, until the count reaches ``n_clusters`` or nothing can be split
      (a branch with one child and no own triangles is just replaced by the
      child's sub-tree, the same triangles).  So the count is capped by the
      number of branches with own triangles: a fern of 14 unbranched fronds
      gives at most 14 clusters;
    * too many: sibling sub-tree clusters (same parent branch; roots count as
      siblings) are grouped by k-means on their centroids (seeded by
      ``random_state``), so a group holds nearby siblings only.  The reduction is
      shared among sibling sets in proportion to their size minus one (largest
      remainders), each set keeping at least one group.

    Clusters are numbered in triangle order (by their first triangle).  Extra
    attributes: ``level_``, ``level_counts_`` (cluster count of each level before
    refinement), ``cluster_branches_`` (per cluster, the tuple of branch ids it
    is made of) and ``cluster_subtree_`` ((K,) bool, True for whole sub-trees of
    those branches, False for a branch's own triangles).
    """

    def _fit(self, model: PlantModel, rng: np.random.Generator) -> np.ndarray:
        br = _branches(model)
        target = self.n_clusters
        L, counts = _closest_level(br, target)
        self.level_ = L
        self.level_counts_ = counts
        ids = np.arange(len(br.level))
        own = [int(b) for b in ids[(br.level < L) & (br.own_n > 0)]]
        subs = [int(b) for b in ids[(br.level == L) & (br.sub_n > 0)]]
        own, subset, count = _split_largest(br, own, subs, target)
        groups = _group_siblings(br, subset, count, target, rng)

        clusters = [((b,), False) for b in own] + [(g, True) for g in groups]
        first = [br.own_start[bs[0]] if not sub else min(br.own_start[b] for b in bs) for bs, sub in clusters]
        clusters = [clusters[i] for i in np.argsort(first, kind="stable")]
        tri_labels = _label_triangles(br, clusters, model.n_triangles)
        self.cluster_branches_ = [bs for bs, _ in clusters]
        self.cluster_subtree_ = np.array([sub for _, sub in clusters], dtype=bool)
        return tri_labels
