"""A whole plant on families of parallel slabs: planes in a few fixed orientations (pure numpy).

The planner's layers (:mod:`shared.cloud.refine`) follow where the leaves are, and their
normals follow the leaves' mean normal, so a crown's layers share a few orientations. Seen
along one of them a whole layer turns edge on and thins out together, and where leaves
overlap (coverage saturates) the views that see few layers square on lose more than the
others gain. The per-leaf plane error cannot see this: it scores each leaf alone. How much
it costs was measured by turning every leaf of the geometry, left at its depth, to the
nearest of K directions (16 views, soft IoU against the geometry): birch 0.811 with the 3
axes, 0.875 with the 3 axes and the 4 diagonals, 0.900 with 13, against 0.771 turned to
its own layer of the default cloud; oak 0.915, 0.951, 0.961 against 0.913.

A slab family is every plane of one orientation; the plant's budget of planes is shared
among the families by the area that faces each best, and each triangle goes to the plane of
least error (:func:`shared.cloud.planes.plane_errors`) among them all, the planes moved to the
weighted median depth of their triangles (which minimises the depth term) until the error
stops falling. The normals never move: fitted to their leaves they collapse onto the
leaves' mean normal and lose what the families are for (birch 0.613 against 0.723).

Shapes: T triangles, K directions, P planes.
"""
from __future__ import annotations

import numpy as np

from shared.cloud.planes import PlaneFit, Triangles, _assign

_DIAGONALS = np.array([[1, 1, 1], [1, -1, 1], [-1, 1, 1], [-1, -1, 1.0]]) / np.sqrt(3.0)
# The orientations a family set offers, as plant-space unit normals (y up; a plant has no
# preferred horizontal axis, so the world's x and z serve).
FAMILIES = {
    "axes": np.eye(3),                              # 3: horizontal slabs and two vertical sets
    "axes_diagonals": np.vstack([np.eye(3), _DIAGONALS]),  # 7: and the 4 body diagonals
}


def family_directions(name: str) -> np.ndarray:
    """(K, 3) unit normals of the family set ``name`` (:data:`FAMILIES`)."""
    if name not in FAMILIES:
        raise ValueError(f"slab family set {name!r} must be one of {sorted(FAMILIES)}")
    return FAMILIES[name].copy()


def group_medians(values: np.ndarray, weights: np.ndarray, groups: np.ndarray, n_groups: int) -> np.ndarray:
    """(n_groups,) the weighted median of the (T,) ``values`` in each of the (T,) ``groups``
    (the lower one where two halves balance; NaN for an empty group), all groups in one sort."""
    order = np.lexsort((values, groups))
    g, v = groups[order], values[order]
    cum = np.cumsum(weights[order])
    start = np.searchsorted(g, np.arange(n_groups))
    end = np.searchsorted(g, np.arange(n_groups), side="right")
    base = np.where(start > 0, cum[np.maximum(start - 1, 0)], 0.0)
    half = base + 0.5 * (cum[np.maximum(end - 1, 0)] - base)
    at = np.searchsorted(cum, half)
    at = np.clip(at, start, np.maximum(end - 1, start))
    return np.where(end > start, v[np.minimum(at, len(v) - 1)], np.nan)


def slab_depths(x: np.ndarray, w: np.ndarray, n: int, iterations: int = 4) -> tuple[np.ndarray, float]:
    """``n`` plane depths for (N,) sorted depths ``x`` of non-negative weights ``w``: weighted
    1D k-medians, Lloyd steps from the evenly spaced weighted quantiles. Returns ((n,) sorted
    depths, sum of w |x - nearest depth|)."""
    if len(x) == 0 or n < 1:
        raise ValueError(f"slab_depths needs depths and n >= 1, got {len(x)} depths and n={n!r}")
    cum = np.cumsum(w) if np.sum(w) > 0 else np.arange(1.0, len(x) + 1)
    at = np.minimum(np.searchsorted(cum, (np.arange(n) + 0.5) / n * cum[-1]), len(x) - 1)
    centres = x[at].astype(np.float64)
    for _ in range(iterations):
        cut = np.searchsorted(x, 0.5 * (centres[1:] + centres[:-1]))  # first index of each next cell
        lo, hi = np.r_[0, cut], np.r_[cut, len(x)]
        base = np.where(lo > 0, cum[np.maximum(lo - 1, 0)], 0.0)
        half = base + 0.5 * (cum[np.maximum(hi - 1, 0)] - base)
        mid = np.clip(np.searchsorted(cum, half), lo, np.maximum(hi - 1, lo))
        moved = np.sort(np.where(hi > lo, x[np.minimum(mid, len(x) - 1)], centres))
        if np.array_equal(moved, centres):
            break
        centres = moved
    near = np.clip(np.searchsorted(0.5 * (centres[1:] + centres[:-1]), x), 0, n - 1)
    return centres, float((w * np.abs(x - centres[near])).sum())


def allocate_slabs(depths: list, weights: list, n_planes: int) -> list[np.ndarray]:
    """Depths of the planes of each family: every family with weight gets one, and each
    further plane goes to the family whose depth error (:func:`slab_depths`) it lowers
    most (ties to the lower family). depths, weights: per family (N_k,) arrays, depths
    sorted. Returns per family its (n_k,) plane depths, sum n_k <= ``n_planes``."""
    live = [k for k in range(len(depths)) if len(depths[k]) and float(np.sum(weights[k])) > 0]
    live = live[:n_planes] if n_planes < len(live) else live
    count = {k: 1 for k in live}
    fits = {k: slab_depths(depths[k], weights[k], 1) for k in live}
    nxt = {k: slab_depths(depths[k], weights[k], 2) for k in live}
    for _ in range(n_planes - len(live)):
        k = max(live, key=lambda j: (fits[j][1] - nxt[j][1], -j), default=None)
        if k is None or fits[k][1] - nxt[k][1] <= 0:
            break
        count[k] += 1
        fits[k] = nxt[k]
        nxt[k] = slab_depths(depths[k], weights[k], min(count[k] + 1, len(depths[k])))
    return [fits[k][0] if k in fits else np.zeros(0) for k in range(len(depths))]


def slab_fit(tris: Triangles, directions: np.ndarray, n_planes: int, iterations: int = 4) -> PlaneFit:
    """Up to ``n_planes`` planes in the (K, 3) ``directions`` and every triangle on its best one.

    A triangle first belongs to the family of least tilt (a leaf's normal, the bark's axis
    held in the plane), and the planes go to the families where they lower the depth error
    most, at the depths that minimise it (:func:`allocate_slabs`; measured on 4 models at 64
    and 128 quads: IoU +0.001 to +0.007 against planes shared by area, at even quantiles).
    Then, until the error stops falling: every triangle to its plane of least error among
    all families, every plane to the weighted median depth of its triangles. Planes left
    empty are dropped. Deterministic.
    """
    d = np.asarray(directions, np.float64)
    if d.ndim != 2 or d.shape[1] != 3 or len(d) == 0:
        raise ValueError(f"directions must be (K, 3) with K >= 1, got shape {d.shape}")
    if not isinstance(n_planes, (int, np.integer)) or n_planes < 1:
        raise ValueError(f"n_planes {n_planes!r} must be a positive int")
    if len(tris) == 0:
        raise ValueError("slab_fit needs at least one triangle")
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    tilt = np.abs(np.abs(tris.direction @ d.T) - tris.leaf[:, None])  # (T, K)
    family = np.argmin(tilt, axis=1)
    weight = tris.area + 1e-12 * (tris.area.sum() <= 0)  # a bare trunk: equal weights
    dweight = tris.depth_weight + 1e-12 * (tris.area.sum() <= 0)
    depths, weights = [], []
    for k in range(len(d)):
        x = tris.centroid[family == k] @ d[k]
        order = np.argsort(x, kind="stable")
        depths.append(x[order])
        weights.append(dweight[family == k][order])
    per_family = allocate_slabs(depths, weights, int(n_planes))
    normals = np.concatenate([np.repeat(d[k][None], len(o), 0) for k, o in enumerate(per_family)])
    offsets = np.concatenate(per_family)
    fit = _assign(tris, normals, offsets)
    for _ in range(iterations):
        depth = np.einsum("tc,tc->t", tris.centroid, normals[fit.owner])
        moved = group_medians(depth, weight, fit.owner, len(normals))
        moved = np.where(np.isnan(moved), offsets, moved)
        better = _assign(tris, normals, moved)
        if better.error >= fit.error:
            break
        fit, offsets = better, moved
    used = np.unique(fit.owner)
    remap = np.full(fit.n_planes, -1)
    remap[used] = np.arange(len(used))
    return PlaneFit(fit.normals[used], fit.offsets[used], remap[fit.owner], fit.errors, fit.error)
