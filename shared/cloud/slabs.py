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

A slab family is every plane of one orientation; the plant's budget of planes goes to the
families where a plane lowers the depth error most (:func:`allocate_slabs`), and each
triangle goes to the plane of least error (:func:`shared.cloud.planes.plane_errors`) among
them all, the planes moved to the median depth of their triangles weighted by the depth
term's factor (which minimises that term) until the error stops falling. The normals
never move: fitted to their leaves they collapse onto the leaves' mean normal and lose what
the families are for (birch 0.613 against 0.723).

Shapes: T triangles, K directions, P planes.
"""
from __future__ import annotations

import numpy as np

from shared.cloud.planes import PlaneFit, Triangles, drop_empty_planes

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


def _run_medians(values: np.ndarray, cum: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Weighted median of each run ``values[start:end]`` (sorted within a run; ``cum`` the
    running sum of the weights over all runs), the lower one where two halves balance, NaN
    for an empty run."""
    base = np.where(start > 0, cum[np.maximum(start - 1, 0)], 0.0)
    half = base + 0.5 * (cum[np.maximum(end - 1, 0)] - base)
    at = np.clip(np.searchsorted(cum, half), start, np.maximum(end - 1, start))
    return np.where(end > start, values[np.minimum(at, len(values) - 1)], np.nan)


def _nearest(centres: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Index of the nearest of the sorted ``centres`` for every ``x``."""
    return np.clip(np.searchsorted(0.5 * (centres[1:] + centres[:-1]), x), 0, len(centres) - 1)


def group_medians(values: np.ndarray, weights: np.ndarray, groups: np.ndarray, n_groups: int) -> np.ndarray:
    """(n_groups,) the weighted median of the (T,) ``values`` in each of the (T,) ``groups``
    (the lower one where two halves balance; NaN for an empty group), all groups in one sort."""
    order = np.lexsort((values, groups))
    g = groups[order]
    ids = np.arange(n_groups)
    return _run_medians(values[order], np.cumsum(weights[order]), np.searchsorted(g, ids),
                        np.searchsorted(g, ids, side="right"))


def slab_depths(x: np.ndarray, w: np.ndarray, n: int, iterations: int = 4) -> tuple[np.ndarray, float]:
    """``n`` plane depths for (N,) sorted depths ``x`` of non-negative weights ``w``: weighted
    1D k-medians, Lloyd steps from the evenly spaced weighted quantiles of the distinct depths.
    A plane left with no depth moves to the depth that costs most where it is. Returns ((n,)
    sorted depths, sum of w |x - nearest depth|); more planes than distinct depths cost 0."""
    if len(x) == 0 or n < 1:
        raise ValueError(f"slab_depths needs depths and n >= 1, got {len(x)} depths and n={n!r}")
    cum = np.cumsum(w) if np.sum(w) > 0 else np.arange(1.0, len(x) + 1)
    distinct = np.unique(x)
    if len(distinct) <= n:  # a plane at every depth
        return np.pad(distinct, (0, n - len(distinct)), mode="edge").astype(np.float64), 0.0
    # quantiles over the distinct depths: one heavy depth cannot take several planes
    first = np.searchsorted(x, distinct)
    dcum = cum[np.r_[first[1:] - 1, len(x) - 1]]
    at = np.minimum(np.searchsorted(dcum, (np.arange(n) + 0.5) / n * dcum[-1]), len(distinct) - 1)
    centres = np.unique(distinct[at]).astype(np.float64)
    while len(centres) < n:  # quantiles that fell on one depth: the next free ones
        free = np.setdiff1d(distinct, centres)
        near = np.abs(free[:, None] - centres[None]).min(1)
        centres = np.sort(np.r_[centres, free[np.argmax(near)]])

    for _ in range(iterations):
        cut = np.searchsorted(x, 0.5 * (centres[1:] + centres[:-1]))  # first index of each next cell
        moved = _run_medians(x, cum, np.r_[0, cut], np.r_[cut, len(x)])
        for j in np.flatnonzero(np.isnan(moved)):  # an empty cell: to the costliest depth
            have = moved[~np.isnan(moved)]
            moved[j] = x[np.argmax(w * np.abs(x - have[_nearest(have, x)]))]
        moved = np.sort(moved)
        if np.array_equal(moved, centres):
            break
        centres = moved
    return centres, float((w * np.abs(x - centres[_nearest(centres, x)])).sum())


def allocate_slabs(depths: list, weights: list, n_planes: int) -> list[np.ndarray]:
    """Depths of the planes of each family: every family with weight gets one (the heaviest,
    when there are fewer planes than families), and each further plane goes to the family
    whose depth error (:func:`slab_depths`) it lowers most (ties to the lower family).
    depths, weights: per family (N_k,) arrays, depths sorted. Returns per family its (n_k,)
    plane depths, sum n_k <= ``n_planes``."""
    live = [k for k in range(len(depths)) if len(depths[k]) and float(np.sum(weights[k])) > 0]
    if n_planes < len(live):  # fewer planes than families: the heaviest families (ties: lower index)
        live = sorted(sorted(live, key=lambda k: -float(np.sum(weights[k])))[:n_planes])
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


def _assign_slabs(along, tilt, dweight, normals, fam_of, offsets) -> PlaneFit:
    """:func:`shared.cloud.planes.assign_planes` for planes in families: a family's planes
    differ only in depth, so a triangle's best among them is the nearest, and only that one
    of each family is scored (T x K errors, not T x P).

    along (T, K) depths along the families; tilt (T, K) the tilt term (area-weighted);
    dweight (T,) the depth term's factor; fam_of (P,) each plane's family; offsets (P,)."""
    n_tri, n_fam = along.shape
    best_err = np.full(n_tri, np.inf)
    owner = np.zeros(n_tri, np.int64)
    for k in range(n_fam):
        planes = np.flatnonzero(fam_of == k)
        if len(planes) == 0:
            continue
        order = planes[np.argsort(offsets[planes], kind="stable")]
        o = offsets[order]
        i = np.clip(np.searchsorted(o, along[:, k]), 1, max(len(o) - 1, 1)) if len(o) > 1 else np.zeros(n_tri, int)
        if len(o) > 1:  # the nearer of the two around it (ties: the lower depth)
            i = np.where(np.abs(along[:, k] - o[i - 1]) <= np.abs(o[i] - along[:, k]), i - 1, i)
        err = tilt[:, k] + dweight * np.abs(along[:, k] - o[i])
        better = err < best_err
        best_err = np.where(better, err, best_err)
        owner = np.where(better, order[i], owner)
    return PlaneFit(normals, offsets, owner, best_err, float(best_err.sum()))


def slab_fit(tris: Triangles, directions: np.ndarray, n_planes: int, iterations: int = 4) -> PlaneFit:
    """Up to ``n_planes`` planes in the (K, 3) ``directions`` and every triangle on its best one.

    A triangle first belongs to the family of least tilt (a leaf's normal, the bark's axis
    held in the plane), and the planes go to the families where they lower the depth error
    most, at the depths that minimise it (:func:`allocate_slabs`; measured on 4 models at 64
    and 128 quads: IoU +0.001 to +0.007 against planes shared by area, at even quantiles).
    Then, until the error stops falling: every triangle to its plane of least error among
    all families, every plane to the median depth of its triangles weighted by the depth
    term's factor. Planes left empty are dropped. Deterministic.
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
    dweight = tris.depth_weight + 1e-12 * (tris.area.sum() <= 0)  # a bare trunk: equal weights
    depths, weights = [], []
    for k in range(len(d)):
        x = tris.centroid[family == k] @ d[k]
        order = np.argsort(x, kind="stable")
        depths.append(x[order])
        weights.append(dweight[family == k][order])
    per_family = allocate_slabs(depths, weights, int(n_planes))
    fam_of = np.concatenate([np.full(len(o), k) for k, o in enumerate(per_family)])
    normals = d[fam_of]
    offsets = np.concatenate(per_family)
    along = tris.centroid @ d.T  # (T, K) depth of every triangle along every family
    tilt *= tris.area[:, None]
    fit = _assign_slabs(along, tilt, dweight, normals, fam_of, offsets)
    for _ in range(iterations):
        moved = group_medians(along[np.arange(len(tris)), fam_of[fit.owner]], dweight, fit.owner, len(normals))
        moved = np.where(np.isnan(moved), offsets, moved)
        better = _assign_slabs(along, tilt, dweight, normals, fam_of, moved)
        if better.error >= fit.error:
            break
        fit, offsets = better, moved
    return drop_empty_planes(fit)
