"""Refinement: more planes where the first build's error is largest (pure numpy).

After the first build (each cluster on the 1 to 3 planes :func:`shared.cloud.planes.allocate`
chose), what is left of the error is mostly parallax: a leaf off its plane lands
beside its place when seen obliquely, and the views differ most where a plane's
triangles spread widest in depth. Refinement offers every cluster a chain of
further options, each one plane more than the last, made by splitting the plane
that carries most of the cluster's error in two:

- in depth, at the weighted median of its triangles' offsets: two parallel
  layers, each at the median of its half (the offset that minimises the depth
  term, an L1 norm);
- or across, at the median along the plane's longest spread, each half on its
  own least-squares plane (a curved frond follows its bend);

whichever leaves less error; its two planes are then fitted to that plane's
own triangles by k-planes (:func:`shared.cloud.planes.fit_planes`). A split
touches no other plane, so a chain of n splits costs about log n passes over
the cluster, not n. The budget then goes where the error falls most per quad,
over the old options and the chains (:func:`refine_allocation`), and the
refined allocation is kept only when its total error is lower; :func:`polish`
then moves every triangle to its best plane of the cluster and the planes to
their triangles, which lowers the error or is not kept. So refinement never
raises the error. Everything is deterministic (medians, stable sorts, ties to
the lower index): a seed gives one cloud.

With refinement, few clusters and many planes each beat many clusters on few
planes: a plane may then gather the leaves of a whole layer of the crown,
wherever they are, and the chain spends the budget on depth, where the
parallax is (mean soft IoU over the 9 models at 64 quads, docs/quality.md).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from shared.cloud.planes import PlaneFit, Triangles, allocate, fit_planes, plane_errors


def weighted_median(x: np.ndarray, w: np.ndarray) -> float:
    """The value of (n,) ``x`` where the cumulative (n,) weight ``w`` reaches half."""
    if len(x) == 0:
        raise ValueError("weighted_median needs at least one value")
    order = np.argsort(x, kind="stable")
    cum = np.cumsum(w[order])
    return float(x[order][min(int(np.searchsorted(cum, 0.5 * cum[-1])), len(x) - 1)])


def _lower_half(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(n,) bool: the values up to the weighted median, or below it where that is all of them
    (a median on the top value of two clusters would leave the upper half empty)."""
    lower = x <= weighted_median(x, w)
    return x < x.max() if lower.all() else lower


def _ls_plane(points: np.ndarray, w: np.ndarray, side: np.ndarray) -> tuple[np.ndarray, float]:
    """Weighted least-squares plane of (n, 3) points, normal turned toward ``side``."""
    mu = (points * w[:, None]).sum(0) / w.sum()
    q = points - mu
    n = np.linalg.eigh((q * w[:, None]).T @ q)[1][:, 0]
    if n @ side < 0:
        n = -n
    return n, float(n @ mu)


def split_candidates(tris: Triangles, normal: np.ndarray, offset: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Two-plane sets (normals (2, 3), offsets (2,)) that split the plane (normal, offset) of
    ``tris`` (the triangles it bakes) in depth and across (module docstring); empty below 4 triangles."""
    if len(tris) < 4:
        return []
    c = tris.centroid
    w = tris.depth_weight + 1e-30
    out = []
    depth = c @ normal - offset
    lo = _lower_half(depth, w)
    hi = ~lo
    if lo.any() and hi.any():
        offs = [offset + weighted_median(depth[m], w[m]) for m in (lo, hi)]
        out.append((np.vstack([normal, normal]), np.array(offs)))
    # Across: the longest in-plane spread of the centroids.
    q = c - (c * w[:, None]).sum(0) / w.sum()
    q -= np.outer(q @ normal, normal)
    along = q @ np.linalg.eigh((q * w[:, None]).T @ q)[1][:, -1]
    lower = _lower_half(along, w)
    halves = [lower, ~lower]
    if all(m.sum() >= 3 for m in halves):
        planes = [_ls_plane(c[m], w[m], normal) for m in halves]
        out.append((np.array([pl[0] for pl in planes]), np.array([pl[1] for pl in planes])))
    return out


def split_once(tris: Triangles, normal: np.ndarray, offset: float, error: float) -> PlaneFit | None:
    """The two-plane fit of the triangles of one plane: the candidate (:func:`split_candidates`)
    whose planes as they are leave less error, after k-planes; None unless it has less
    than ``error``, the plane's own."""
    cands = split_candidates(tris, normal, offset)
    if not cands:
        return None
    start = min(cands, key=lambda c: plane_errors(tris, *c).min(axis=1).sum())
    two = fit_planes(tris, *start)
    return two if two.n_planes == 2 and two.error < error else None


class Option(NamedTuple):
    """What :func:`shared.cloud.planes.allocate` needs of an option: its quads and error."""

    n_planes: int
    error: float


class SplitChain:
    """A cluster's fit and the splits that refine it, one plane more per step.

    Step k's fit is rebuilt on demand (:meth:`fit`): storing a (t,) owner per step
    would cost the cluster's size times the chain's length.
    """

    def __init__(self, tris: Triangles, start: PlaneFit, max_planes: int):
        self.start = start
        self.steps: list[tuple[int, np.ndarray, PlaneFit]] = []  # (split plane, its triangles, their 2-plane fit)
        self.options: list[Option] = []
        owner, errors = start.owner.copy(), start.errors.copy()
        normals, offsets = start.normals, start.offsets
        per_plane = np.bincount(owner, weights=errors, minlength=start.n_planes)
        stuck = np.zeros(start.n_planes, bool)  # no split lowers it; a split leaves the others as they were
        total = float(errors.sum())
        while len(normals) < max_planes:
            for p in np.argsort(-per_plane, kind="stable"):
                if stuck[p]:
                    continue
                own = np.flatnonzero(owner == p)
                two = split_once(tris[own], normals[p], float(offsets[p]), float(per_plane[p]))
                if two is not None:
                    break
                stuck[p] = True
            else:
                break
            p, new = int(p), len(normals)
            normals, offsets = _apply(normals, offsets, owner, errors, (p, own, two))
            total += two.error - per_plane[p]
            per_plane = np.r_[per_plane, 0.0]
            per_plane[p] = two.errors[two.owner == 0].sum()
            per_plane[new] = two.errors[two.owner == 1].sum()
            stuck = np.r_[stuck, False]
            self.steps.append((p, own, two))
            self.options.append(Option(len(normals), total))

    def fit(self, k: int) -> PlaneFit:
        """The start with its first ``k`` splits (k = 0: the start itself)."""
        if not 0 <= k <= len(self.steps):
            raise ValueError(f"step {k!r} must be within 0..{len(self.steps)}")
        owner, errors = self.start.owner.copy(), self.start.errors.copy()
        normals, offsets = self.start.normals, self.start.offsets
        for step in self.steps[:k]:
            normals, offsets = _apply(normals, offsets, owner, errors, step)
        return PlaneFit(normals, offsets, owner, errors, float(errors.sum()))


def _apply(normals, offsets, owner, errors, step) -> tuple[np.ndarray, np.ndarray]:
    """One split (plane p, its triangles, their two-plane fit): plane p becomes the first
    of the two, the second is appended; ``owner`` and ``errors`` are updated in place."""
    p, own, two = step
    normals = np.vstack([normals, two.normals[1:]])
    offsets = np.r_[offsets, two.offsets[1:]]
    normals[p], offsets[p] = two.normals[0], two.offsets[0]
    owner[own] = np.where(two.owner == 0, p, len(normals) - 1)
    errors[own] = two.errors
    return normals, offsets


def polish(tris_of: list[Triangles], fits: list[PlaneFit]) -> tuple[list[PlaneFit], float]:
    """Each fit after k-planes over its whole cluster (every triangle to its best plane,
    every plane to its triangles) where that lowers its error (planes left empty are
    dropped), and their total error."""
    out = []
    for tris, fit in zip(tris_of, fits):
        moved = fit_planes(tris, fit.normals, fit.offsets)
        out.append(moved if moved.error < fit.error else fit)
    return out, sum(f.error for f in out)


def refine_allocation(tris_of: list[Triangles], options: list[list[PlaneFit]], choice: list[int],
                      budget: int, chain_factor: float = 3.0) -> tuple[list[PlaneFit], float]:
    """Each cluster's fit after refinement, and their total error: a :class:`SplitChain`
    from each cluster's last option (up to ``chain_factor`` times its share of the
    budget) is added after it and the budget is allocated again over all of them;
    the first allocation when that does not lower its error. (:func:`polish` the
    winner: it costs a pass over every triangle and every plane.)

    tris_of : per cluster, the :class:`Triangles` its options were fitted to.
    """
    if chain_factor <= 0:
        raise ValueError(f"chain_factor {chain_factor!r} must be > 0")
    first = [opts[j] for opts, j in zip(options, choice)]
    old = sum(f.error for f in first)
    if sum(f.n_planes for f in first) >= budget:
        return first, old
    max_planes = max(3, int(np.ceil(chain_factor * budget / len(options))))
    chains = [SplitChain(t, opts[-1], max_planes) for t, opts in zip(tris_of, options)]
    grown = [list(opts) + chain.options for opts, chain in zip(options, chains)]
    fits = [opts[j] if j < len(opts) else chain.fit(j - len(opts) + 1)
            for opts, chain, j in zip(options, chains, allocate(grown, budget))]
    new = sum(f.error for f in fits)
    return (fits, new) if new < old else (first, old)
