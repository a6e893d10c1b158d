"""Clustering a plant's triangles into groups that billboards represent well.

Paper, sec. 2: instead of clustering triangles in plane space as the original
billboard clouds do, "a clustering algorithm [is applied] directly to the
vertices of the triangles that constitute the tree model"; every cluster is
then represented by one or more billboards depending on the shape of its point
cloud.  Three clusterers are offered, all in scikit-learn estimator style::

    c = make_clusterer("hierarchy", n_clusters=64, random_state=0).fit(model)
    c.labels_            # (T,) int32, one cluster per triangle, 0 .. n_clusters_-1
    c.n_clusters_        # clusters found, every label value used
    c.cluster_centers_   # (n_clusters_, 3) mean of the corners of each cluster's triangles

* :class:`KMeansClustering` -- standard k-means on the vertices (Fig. 1c baseline).
* :class:`IsodataClustering` -- isodata with split and merge, modified so the
  clusters come out flat and thin instead of compact.
* :class:`HierarchyClustering` -- uses the model's branch hierarchy: a branching
  level is covered completely by sub-tree clusters; the branches below it
  (trunk, main limbs) are clusters of their own triangles.

The vertex methods turn vertex labels into triangle labels by majority: a
triangle takes the label that at least two of its corners share, and when all
three differ, the label (of those three) whose cluster is nearest to the
triangle's centroid.  Labels that no triangle takes are dropped and the rest
renumbered, so a request that cannot be met gives fewer clusters, never empty
ones.  ``random_state`` is ``None`` (fresh entropy), an int >= 0 or a
``numpy.random.Generator``; an int makes ``fit`` deterministic.
"""
from __future__ import annotations

import heapq
import math
import numbers

import numpy as np
from scipy.spatial import cKDTree

from shared.plant.model import PlantModel

__all__ = [
    "METHODS", "KMeansClustering", "IsodataClustering", "HierarchyClustering", "make_clusterer", "cluster_extents",
]

METHODS = ("kmeans", "isodata", "hierarchy")

# Distance matrices are computed in row blocks of at most this many multiply-adds.
# OpenBLAS runs products this small on one thread; bigger ones with an inner
# dimension of 3 to 9 gain nothing from threads and slow down badly when the
# cores are busy.  Small blocks also stay in cache.
_BLOCK = 1 << 17
_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))  # upper triangle of a 3x3 matrix
_PAIR_I = [i for i, _ in _PAIRS]
_PAIR_J = [j for _, j in _PAIRS]


# ---- parameter checks -------------------------------------------------------------
def _check_int(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name}={value!r} must be an int >= {minimum}")
    if value < minimum:
        raise ValueError(f"{name}={value!r} must be >= {minimum}")
    return int(value)


def _check_float(name: str, value, minimum: float, *, strict: bool = False, maximum: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise ValueError(f"{name}={value!r} must be a finite number")
    if value < minimum or (strict and value == minimum) or (maximum is not None and value > maximum):
        lo = f"> {minimum}" if strict else f">= {minimum}"
        hi = f" and <= {maximum}" if maximum is not None else ""
        raise ValueError(f"{name}={value!r} must be {lo}{hi}")
    return float(value)


def _check_random_state(value) -> None:
    if value is None or isinstance(value, np.random.Generator):
        return
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise ValueError(f"random_state={value!r} must be None, an int >= 0 or a numpy.random.Generator")


def _rng(random_state) -> np.random.Generator:
    if isinstance(random_state, np.random.Generator):
        return random_state
    return np.random.default_rng(None if random_state is None else int(random_state))


def _check_model(model) -> None:
    if not isinstance(model, PlantModel):
        raise TypeError(f"fit expects a PlantModel, got {type(model).__name__}")
    if model.n_triangles == 0:
        raise ValueError(f"model {model.name!r} has no triangles (n_triangles=0) to cluster")
    if not np.all(np.isfinite(model.positions)):
        raise ValueError(f"model {model.name!r} has non-finite vertex positions")


# ---- shared geometry helpers ---------------------------------------------------------
def _model_vertices(model: PlantModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Used vertex ids, their positions (float64, centred), the centre and the model size.

    The size is the diagonal of the bounding box of the used vertices (> 0).
    """
    used = np.zeros(len(model.positions), dtype=bool)
    used[model.triangles.ravel()] = True
    vid = np.flatnonzero(used)
    pts = model.positions[vid].astype(np.float64)
    centre = pts.mean(0)
    pts -= centre
    size = float(np.linalg.norm(pts.max(0) - pts.min(0)))
    return vid, pts, centre, size if size > 0 else 1.0


def _sample(n: int, max_samples: int | None, rng: np.random.Generator) -> np.ndarray | None:
    """Indices of a uniform subsample (sorted), or None for all points."""
    if max_samples is None or n <= max_samples:
        return None
    return np.sort(rng.choice(n, size=max_samples, replace=False))


def _weighted_sums(labels: np.ndarray, x: np.ndarray, k: int) -> np.ndarray:
    return np.stack([np.bincount(labels, weights=x[:, i], minlength=k) for i in range(x.shape[1])], 1)


def _block_rows(cols: int, inner: int) -> int:
    return max(64, _BLOCK // max(1, cols * inner))


def _affine(f: np.ndarray, coef: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """``f @ coef + bias`` (N, K), row block by row block."""
    out = np.empty((len(f), coef.shape[1]))
    step = _block_rows(coef.shape[1], f.shape[1])
    for s in range(0, len(f), step):
        np.matmul(f[s:s + step], coef, out=out[s:s + step])
    out += bias
    return out


def _affine_argmin(f: np.ndarray, coef: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """Row-wise argmin of ``f @ coef + bias`` without holding the (N, K) matrix."""
    if coef.shape[1] == 1:
        return np.zeros(len(f), dtype=np.int64)
    out = np.empty(len(f), dtype=np.int64)
    step = _block_rows(coef.shape[1], f.shape[1])
    for s in range(0, len(f), step):
        d = f[s:s + step] @ coef
        d += bias
        out[s:s + step] = np.argmin(d, 1)
    return out


def _sq_dists(x: np.ndarray, c: np.ndarray, xx: np.ndarray) -> np.ndarray:
    """(N, K) squared distances between rows of ``x`` (with ``xx = |x|^2``) and centres ``c``."""
    d = _affine(x, -2.0 * c.T, np.einsum("ij,ij->i", c, c))
    d += xx[:, None]
    np.maximum(d, 0.0, out=d)
    return d


def _nearest(x: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Index of the nearest centre for each row of ``x``."""
    return _affine_argmin(x, -2.0 * c.T, np.einsum("ij,ij->i", c, c))


def _kmeans_pp(x: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """Greedy k-means++ seeding (Arthur & Vassilvitskii 2007) with 2 + ln k trials per centre.

    Returns up to ``k`` centres; fewer when the points have fewer distinct positions.
    """
    n = len(x)
    xx = np.einsum("ij,ij->i", x, x)
    first = int(rng.integers(n))
    centres = [first]
    closest = _sq_dists(x, x[first:first + 1], xx)[:, 0]
    pot = closest.sum()
    trials = 2 + int(math.log(k)) if k > 1 else 1
    for _ in range(1, min(k, n)):
        if pot <= 0.0:
            break  # every point sits on a centre already
        cand = np.searchsorted(np.cumsum(closest), rng.random(trials) * pot)
        cand = np.minimum(cand, n - 1)
        d = np.minimum(closest[None, :], _sq_dists(x, x[cand], xx).T)
        pots = d.sum(1)
        best = int(np.argmin(pots))
        if closest[cand[best]] <= 0.0:
            break
        centres.append(int(cand[best]))
        closest, pot = d[best], pots[best]
    return x[centres].copy()


def _lloyd(x: np.ndarray, c: np.ndarray, max_iter: int, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Lloyd iterations from centres ``c``; returns (centres, labels).

    Stops when the summed squared centre shift is at most ``tol`` times the mean
    per-axis variance of ``x`` (scikit-learn's rule).  An empty cluster is moved
    to the point farthest from its current centre.
    """
    k = len(c)
    tol_abs = tol * float(x.var(0).mean())
    labels = np.zeros(len(x), dtype=np.int64)
    for _ in range(max_iter):
        labels = _nearest(x, c)
        counts = np.bincount(labels, minlength=k)
        new = c.copy()
        nz = counts > 0
        new[nz] = _weighted_sums(labels, x, k)[nz] / counts[nz, None]
        empty = np.flatnonzero(~nz)
        if len(empty):
            own = ((x - c[labels]) ** 2).sum(1)
            far = np.argsort(-own, kind="stable")[:len(empty)]
            new[empty[:len(far)]] = x[far]
        shift = float(((new - c) ** 2).sum())
        c = new
        if shift <= tol_abs and not len(empty):
            break
    labels = _nearest(x, c)
    return c, labels


def _triangle_labels(triangles: np.ndarray, vlabels: np.ndarray, tie_cost) -> np.ndarray:
    """Majority of the three corner labels; when all differ, ``tie_cost(tri_ids, labels)``
    (lower is better) picks among the three."""
    a, b, c = vlabels[triangles[:, 0]], vlabels[triangles[:, 1]], vlabels[triangles[:, 2]]
    lab = np.where((a == b) | (a == c), a, np.where(b == c, b, -1))
    tie = np.flatnonzero(lab < 0)
    if len(tie):
        cand = np.stack([a[tie], b[tie], c[tie]], 1)
        cost = np.stack([tie_cost(tie, cand[:, j]) for j in range(3)], 1)
        lab[tie] = cand[np.arange(len(tie)), np.argmin(cost, 1)]
    return lab


def _triangle_corners(model: PlantModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The three (T, 3) float64 corner arrays of every triangle."""
    p = model.positions
    t = model.triangles
    return tuple(p[t[:, i]].astype(np.float64) for i in range(3))


def _triangle_centroids(model: PlantModel) -> np.ndarray:
    a, b, c = _triangle_corners(model)
    a += b
    a += c
    a /= 3.0
    return a


def _finish(est, model: PlantModel, tri_labels: np.ndarray) -> None:
    """Renumber labels to 0..K-1 (dropping unused ones, keeping their order) and set
    ``labels_``, ``n_clusters_`` and ``cluster_centers_`` (mean of triangle corners)."""
    _, inverse = np.unique(tri_labels, return_inverse=True)
    labels = inverse.astype(np.int32).ravel()
    k = int(labels.max()) + 1
    centroid = _triangle_centroids(model)
    counts = np.bincount(labels, minlength=k)
    est.labels_ = labels
    est.n_clusters_ = k
    est.cluster_centers_ = _weighted_sums(labels, centroid, k) / counts[:, None]


def cluster_extents(model: PlantModel, labels: np.ndarray) -> np.ndarray:
    """(K, 3) principal extents (sqrt of covariance eigenvalues, largest first) of the
    corner points of each cluster's triangles.  ``extents[:, 2] / extents[:, 0]`` is a
    cluster's thinness: 0 for a flat cluster, 1 for a round one."""
    labels = np.asarray(labels)
    k = int(labels.max()) + 1
    corners = model.positions[model.triangles].astype(np.float64)  # (T, 3, 3)
    corners -= corners.reshape(-1, 3).mean(0)
    lab3 = np.repeat(labels, 3)
    pts = corners.reshape(-1, 3)
    n, s, m = _moments(pts, lab3, k)
    _, ext, _ = _shapes(n, s, m)
    return ext[:, ::-1]


# ---- moments (for isodata and extents) ---------------------------------------------------
def _moments(x: np.ndarray, labels: np.ndarray, k: int):
    """Counts (K,), sums (K, 3) and second moments (K, 3, 3) per label."""
    n = np.bincount(labels, minlength=k).astype(np.float64)
    s = _weighted_sums(labels, x, k)
    m = np.empty((k, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            m[:, i, j] = m[:, j, i] = np.bincount(labels, weights=x[:, i] * x[:, j], minlength=k)
    return n, s, m


def _shapes(n: np.ndarray, s: np.ndarray, m: np.ndarray):
    """Means (K, 3), principal extents ascending (K, 3) and axes (K, 3, 3; column j
    belongs to extent j) from moments."""
    nn = np.maximum(n, 1.0)
    mu = s / nn[:, None]
    cov = m / nn[:, None, None] - mu[:, :, None] * mu[:, None, :]
    w, v = np.linalg.eigh(cov)
    return mu, np.sqrt(np.clip(w, 0.0, None)), v


# ---- k-means -----------------------------------------------------------------------
class KMeansClustering:
    """Standard k-means on the model's vertices (paper Fig. 1c, [Fuk90]).

    Parameters
    ----------
    n_clusters : clusters wanted (>= 1).
    random_state : None, int >= 0 or numpy Generator.
    max_iter : Lloyd iterations at most (>= 1).
    tol : relative centre-shift tolerance for convergence (>= 0).
    n_init : k-means++ seedings tried; the one with the lowest inertia is kept (>= 1).
    max_samples : fit on at most this many randomly chosen vertices (None: all);
        every vertex is then assigned to its nearest centre.

    Vertices are seeded with greedy k-means++ and refined by Lloyd iterations;
    each triangle takes the label of most of its corners (see module docs).
    """

    def __init__(self, n_clusters: int = 8, random_state=None, *, max_iter: int = 100, tol: float = 1e-4,
                 n_init: int = 1, max_samples: int | None = 20000):
        self.n_clusters = n_clusters
        self.random_state = random_state
        self.max_iter = max_iter
        self.tol = tol
        self.n_init = n_init
        self.max_samples = max_samples
        self._validate()

    def _validate(self) -> None:
        _check_int("n_clusters", self.n_clusters, 1)
        _check_random_state(self.random_state)
        _check_int("max_iter", self.max_iter, 1)
        _check_float("tol", self.tol, 0.0)
        _check_int("n_init", self.n_init, 1)
        if self.max_samples is not None:
            _check_int("max_samples", self.max_samples, 1)

    def fit(self, model: PlantModel) -> "KMeansClustering":
        self._validate()
        _check_model(model)
        rng = _rng(self.random_state)
        vid, pts, centre, _ = _model_vertices(model)
        sub = _sample(len(pts), self.max_samples, rng)
        x = pts if sub is None else pts[sub]
        best, best_inertia = None, np.inf
        for _ in range(self.n_init):
            c = _kmeans_pp(x, self.n_clusters, rng)
            c, lab = _lloyd(x, c, self.max_iter, self.tol)
            inertia = float(((x - c[lab]) ** 2).sum())
            if inertia < best_inertia:
                best, best_inertia = c, inertia
        vlabels = np.zeros(len(model.positions), dtype=np.int64)
        vlabels[vid] = _nearest(pts, best)
        tri_centroid = _triangle_centroids(model) - centre

        def tie_cost(tri, lab):
            return ((tri_centroid[tri] - best[lab]) ** 2).sum(1)

        _finish(self, model, _triangle_labels(model.triangles, vlabels, tie_cost))
        self.inertia_ = best_inertia
        return self


# ---- isodata -------------------------------------------------------------------------
class IsodataClustering:
    """Isodata [BH65] with split and merge, modified to give flat, thin clusters.

    A billboard represents a cluster well when its points lie close to one plane,
    so the quantity isodata controls here is a cluster's *thickness*: the square
    root of the smallest eigenvalue of its vertex covariance (its smallest
    principal extent ``s3``; ``s1 >= s2 >= s3``).  ``D`` is the diagonal of the
    model's bounding box and the threshold is ``thickness * D``.

    The exact procedure, on (a random subsample of at most ``max_samples``) vertices:

    1. Seed ``ceil(n_clusters / 2)`` centres with k-means++ and run 3 Lloyd steps.
    2. Repeat for at most ``max_rounds`` rounds:

       a. *Assignment* (``assign_iter`` times): recompute each cluster's mean ``mu``
          and plane normal ``e3`` (3rd principal axis), then give every vertex to
          the cluster minimising the flatness-weighted distance
          ``|x - mu|^2 + flatness * ((x - mu) . e3)^2``, so points far from a
          cluster's plane are pushed out and clusters grow along their plane
          (a cluster reaches ``sqrt(1 + flatness)`` times as far in its plane
          as across it: 4 for the default 15).
          Clusters with fewer than ``min_size`` vertices are dissolved.
       b. *Split* -- while fewer than ``n_clusters``: split the thickest clusters
          (largest ``s3``, at most ``n_clusters - K`` per round, only clusters with
          at least ``2 * min_size`` vertices) by the plane through ``mu``
          perpendicular to their ``split_axis``-th principal axis (default 1, the
          longest: cutting across the length halves a curved or bulky cluster's
          bending and leaves two flatter pieces).
       c. *Merge* -- while more than ``n_clusters``: merge neighbouring pairs (each
          cluster with its ``neighbours`` nearest centres) whose union is thinnest,
          union thickness computed exactly from summed moments; each cluster takes
          part in at most one merge per round.
       d. *Exchange* -- at exactly ``n_clusters``: if the thickest cluster has
          ``s3 > thickness * D`` and some neighbouring pair (not containing it) has a
          union with ``s3 < thickness * D``, merge that pair and split the thick
          cluster (the count stays put); at most ``max(1, n_clusters // 8)``
          exchanges per round, thickest first.
       e. Stop when a round at ``n_clusters`` makes no exchange and its last
          assignment moved at most ``tol`` (a fraction) of the vertices, or when
          below ``n_clusters`` nothing can be split any more.
    3. Assign every vertex with the final means, normals and distance; each
       triangle takes the label of most of its corners.

    The result has ``n_clusters`` clusters unless the model cannot give that many
    (then fewer).

    Parameters
    ----------
    n_clusters, random_state : as for :class:`KMeansClustering`.
    thickness : split/merge threshold as a fraction of the model diagonal (> 0).
    flatness : weight of the off-plane distance in the assignment (>= 0; 0 is k-means).
    split_axis : 1, 2 or 3, the principal axis a split cuts across (1 = longest).
    max_rounds, assign_iter : iteration limits (>= 1).
    min_size : smallest cluster in (sampled) vertices (>= 1).
    neighbours : merge candidates per cluster (>= 1).
    tol : fraction of moved vertices below which a round counts as converged (0..1).
    max_samples : vertices used for the fit (None: all).

    The flatness-weighted assignment is what makes the clusters flat: on the
    110k-triangle oak the mean ``s3 / s1`` over 64 clusters is about 0.25,
    against about 0.53 for k-means (0.53 also with ``flatness=0``, where only
    the thickness-driven split/merge/exchange acts).  ``threshold_`` holds
    ``thickness * D`` in model units after ``fit``.
    """

    def __init__(self, n_clusters: int = 8, random_state=None, *, thickness: float = 0.01, flatness: float = 15.0,
                 split_axis: int = 1, max_rounds: int = 30, assign_iter: int = 2, min_size: int = 4,
                 neighbours: int = 4, tol: float = 0.005, max_samples: int | None = 20000):
        self.n_clusters = n_clusters
        self.random_state = random_state
        self.thickness = thickness
        self.flatness = flatness
        self.split_axis = split_axis
        self.max_rounds = max_rounds
        self.assign_iter = assign_iter
        self.min_size = min_size
        self.neighbours = neighbours
        self.tol = tol
        self.max_samples = max_samples
        self._validate()

    def _validate(self) -> None:
        _check_int("n_clusters", self.n_clusters, 1)
        _check_random_state(self.random_state)
        _check_float("thickness", self.thickness, 0.0, strict=True)
        _check_float("flatness", self.flatness, 0.0)
        if _check_int("split_axis", self.split_axis, 1) > 3:
            raise ValueError(f"split_axis={self.split_axis!r} must be 1, 2 or 3")
        _check_int("max_rounds", self.max_rounds, 1)
        _check_int("assign_iter", self.assign_iter, 1)
        _check_int("min_size", self.min_size, 1)
        _check_int("neighbours", self.neighbours, 1)
        _check_float("tol", self.tol, 0.0, maximum=1.0)
        if self.max_samples is not None:
            _check_int("max_samples", self.max_samples, 1)

    # -- pieces -----------------------------------------------------------------------
    def _assign(self, x: np.ndarray, mu: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """Label of the cluster minimising ``|x - mu|^2 + flatness * ((x - mu) . n)^2``.

        Up to the per-point constant ``|x|^2`` that distance is linear in the
        features ``(x, x x^T)``, so all clusters are scored with one matrix product.
        """
        if len(mu) == 1:
            return np.zeros(len(x), dtype=np.int64)
        beta = self.flatness
        mn = np.einsum("ij,ij->i", mu, normal)
        coef = np.empty((9, len(mu)))
        coef[:3] = (-2.0 * mu - 2.0 * beta * mn[:, None] * normal).T
        for r, (i, j) in enumerate(_PAIRS):
            coef[3 + r] = beta * normal[:, i] * normal[:, j] * (1.0 if i == j else 2.0)
        bias = np.einsum("ij,ij->i", mu, mu) + beta * mn * mn
        out = np.empty(len(x), dtype=np.int64)
        step = 64 * _block_rows(len(mu), 9)  # features are built for 64 blocks at a time
        for s in range(0, len(x), step):
            xs = x[s:s + step]
            feats = np.concatenate([xs, xs[:, _PAIR_I] * xs[:, _PAIR_J]], 1)
            out[s:s + step] = _affine_argmin(feats, coef, bias)
        return out

    def _frame(self, x, labels, k):
        n, s, m = _moments(x, labels, k)
        mu, ext, axes = _shapes(n, s, m)
        return n, s, m, mu, ext, axes

    def fit(self, model: PlantModel) -> "IsodataClustering":
        self._validate()
        _check_model(model)
        rng = _rng(self.random_state)
        vid, pts, centre, size = _model_vertices(model)
        sub = _sample(len(pts), self.max_samples, rng)
        x = pts if sub is None else pts[sub]
        target = self.n_clusters
        limit = self.thickness * size
        axis_col = 3 - self.split_axis  # extents/axes are stored ascending
        min_size = min(self.min_size, max(1, len(x) // max(1, 2 * target)))

        c = _kmeans_pp(x, max(1, -(-target // 2)), rng)
        _, labels = _lloyd(x, c, 3, 0.0)
        k = len(c)
        self.n_rounds_ = 0
        for rnd in range(self.max_rounds):
            self.n_rounds_ = rnd + 1
            moved = len(x)
            for _ in range(self.assign_iter):
                n, s, m, mu, ext, axes = self._frame(x, labels, k)
                new = self._assign(x, mu, axes[:, :, 0])
                moved = int((new != labels).sum())
                labels = new
                counts = np.bincount(labels, minlength=k)
                keep = counts >= min_size
                if not keep.all():
                    if keep.any():
                        n, s, m, mu, ext, axes = self._frame(x, labels, k)
                        labels = self._assign(x, mu[keep], axes[keep][:, :, 0])
                    else:
                        labels = np.zeros(len(x), dtype=np.int64)
                _, labels = np.unique(labels, return_inverse=True)
                labels = labels.ravel()
                k = int(labels.max()) + 1
            n, s, m, mu, ext, axes = self._frame(x, labels, k)
            thick = ext[:, 0]
            changed = False
            if k < target:
                order = np.argsort(-thick, kind="stable")
                order = order[n[order] >= 2 * min_size][:target - k]
                labels, k, changed = self._split(x, labels, k, order, mu, axes[:, :, axis_col], min_size)
            elif k > target:
                pairs = self._merge_pairs(n, s, m, mu, k - target, None, np.inf)
                labels, k = self._merge(labels, pairs)
                changed = bool(pairs)
            else:
                labels, k, changed = self._exchange_round(x, labels, k, n, s, m, mu, ext, axes, axis_col, limit,
                                                          min_size)
            if not changed and moved <= self.tol * len(x):
                break  # converged at n_clusters, or nothing left that can be split
        n, s, m, mu, ext, axes = self._frame(x, labels, k)
        normal = axes[:, :, 0]
        vlabels = np.zeros(len(model.positions), dtype=np.int64)
        vlabels[vid] = self._assign(pts, mu, normal)
        tri_centroid = _triangle_centroids(model) - centre

        def tie_cost(tri, lab):
            diff = tri_centroid[tri] - mu[lab]
            return (diff ** 2).sum(1) + self.flatness * np.einsum("ij,ij->i", diff, normal[lab]) ** 2

        _finish(self, model, _triangle_labels(model.triangles, vlabels, tie_cost))
        self.threshold_ = limit
        return self

    @staticmethod
    def _split(x, labels, k, clusters, mu, axis, min_size):
        labels = labels.copy()
        changed = False
        for cl in clusters:
            idx = np.flatnonzero(labels == cl)
            side = (x[idx] - mu[cl]) @ axis[cl] >= 0.0
            ns = int(side.sum())
            if ns < min_size or len(idx) - ns < min_size:
                continue
            labels[idx[side]] = k
            k += 1
            changed = True
        return labels, k, changed

    def _merge_pairs(self, n, s, m, mu, wanted, exclude, below):
        """Up to ``wanted`` disjoint neighbouring pairs with the thinnest unions (union
        thickness < ``below``), as (i, j) with i < j."""
        k = len(n)
        if k < 2 or wanted <= 0:
            return []
        nb = min(k - 1, self.neighbours)
        _, idx = cKDTree(mu).query(mu, k=nb + 1)
        idx = np.asarray(idx).reshape(k, nb + 1)
        i = np.repeat(np.arange(k), nb + 1)
        j = idx.ravel()
        ok = i < j
        pairs = np.unique(np.stack([i[ok], j[ok]], 1), axis=0)
        if not len(pairs) and k >= 2:
            pairs = np.array([[0, 1]])
        a, b = pairs[:, 0], pairs[:, 1]
        _, ext, _ = _shapes(n[a] + n[b], s[a] + s[b], m[a] + m[b])
        union = ext[:, 0]
        order = np.argsort(union, kind="stable")
        used = np.zeros(k, dtype=bool)
        if exclude is not None:
            used[list(exclude)] = True
        out = []
        for p in order:
            if union[p] >= below:
                break
            u, v = pairs[p]
            if used[u] or used[v]:
                continue
            used[u] = used[v] = True
            out.append((int(u), int(v)))
            if len(out) >= wanted:
                break
        return out

    @staticmethod
    def _merge(labels, pairs):
        if not pairs:
            return labels, int(labels.max()) + 1
        remap = np.arange(int(labels.max()) + 1)
        for u, v in pairs:
            remap[v] = u
        _, inv = np.unique(remap[labels], return_inverse=True)
        inv = inv.ravel()
        return inv, int(inv.max()) + 1

    def _exchange_round(self, x, labels, k, n, s, m, mu, ext, axes, axis_col, limit, min_size):
        """Merge thin neighbouring pairs and split as many of the thickest clusters
        (count unchanged); returns (labels, k, changed)."""
        thick = ext[:, 0]
        cand = [int(c) for c in np.argsort(-thick, kind="stable")
                if thick[c] > limit and n[c] >= 2 * min_size][:max(1, self.n_clusters // 8)]
        pairs = self._merge_pairs(n, s, m, mu, len(cand), set(cand), limit) if cand else []
        if not pairs:
            return labels, k, False
        new, k2, changed = self._split(x, labels, k, cand[:len(pairs)], mu, axes[:, :, axis_col], min_size)
        if not changed:
            return labels, k, False
        new, k2 = self._merge(new, pairs[:k2 - k])
        return new, k2, True


# ---- hierarchy -------------------------------------------------------------------------
class HierarchyClustering:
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

    def __init__(self, n_clusters: int = 8, random_state=None):
        self.n_clusters = n_clusters
        self.random_state = random_state
        self._validate()

    def _validate(self) -> None:
        _check_int("n_clusters", self.n_clusters, 1)
        _check_random_state(self.random_state)

    def fit(self, model: PlantModel) -> "HierarchyClustering":
        self._validate()
        _check_model(model)
        rng = _rng(self.random_state)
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

        # Level whose count is closest to the request.
        target = self.n_clusters
        counts = [int(((level < lv) & (own_n > 0)).sum() + ((level == lv) & (sub_n > 0)).sum())
                  for lv in range(int(level.max()) + 1)]
        L = int(np.argmin([abs(c - target) for c in counts]))
        self.level_ = L
        self.level_counts_ = counts

        own = [int(b) for b in ids[(level < L) & (own_n > 0)]]
        subs = [int(b) for b in ids[(level == L) & (sub_n > 0)]]

        # Too few: split the largest sub-trees.
        count = len(own) + len(subs)
        heap = [(-extent[b], b) for b in subs]
        heapq.heapify(heap)
        subset = set(subs)
        while count < target and heap:
            _, b = heapq.heappop(heap)
            parts = ([b] if own_n[b] > 0 else [], children[b])
            if not parts[1]:
                continue  # no sub-branches: cannot be split
            if len(parts[0]) + len(parts[1]) < 2:  # one child, no own triangles: same triangles
                subset.discard(b)
                subset.add(parts[1][0])
                heapq.heappush(heap, (-extent[parts[1][0]], parts[1][0]))
                continue
            subset.discard(b)
            own.extend(parts[0])
            for ch in parts[1]:
                subset.add(ch)
                heapq.heappush(heap, (-extent[ch], ch))
            count += len(parts[0]) + len(parts[1]) - 1

        # Too many: group sibling sub-trees spatially.
        groups: list[tuple[int, ...]] = [(b,) for b in sorted(subset)]
        if count > target:
            by_parent: dict[int, list[int]] = {}
            for b in sorted(subset):
                by_parent.setdefault(int(parent[b]), []).append(b)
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
                pts = centroid[v]
                kk = len(v) - int(c)
                cen = _kmeans_pp(pts, kk, rng)
                cen, lab = _lloyd(pts, cen, 100, 0.0)
                for g in np.unique(lab):
                    groups.append(tuple(int(v[i]) for i in np.flatnonzero(lab == g)))

        clusters = [((b,), False) for b in own] + [(g, True) for g in groups]
        first = [own_start[bs[0]] if not sub else min(own_start[b] for b in bs) for bs, sub in clusters]
        clusters = [clusters[i] for i in np.argsort(first, kind="stable")]
        tri_labels = np.full(model.n_triangles, -1, dtype=np.int64)
        # The chosen own ranges and sub-trees are disjoint and cover every triangle.
        for lab, (bs, sub) in enumerate(clusters):
            for b in bs:
                stop = sub_stop[b] if sub else own_stop[b]
                tri_labels[own_start[b]:stop] = lab
        if np.any(tri_labels < 0):  # cannot happen for a valid model; keep every triangle labelled
            raise RuntimeError("hierarchy clustering left triangles unlabelled")
        _finish(self, model, tri_labels)
        self.cluster_branches_ = [bs for bs, _ in clusters]
        self.cluster_subtree_ = np.array([sub for _, sub in clusters], dtype=bool)
        return self


_CLASSES = {"kmeans": KMeansClustering, "isodata": IsodataClustering, "hierarchy": HierarchyClustering}


def make_clusterer(method: str, n_clusters: int, random_state=None, **kw):
    """A clusterer by name (one of :data:`METHODS`); ``kw`` go to its constructor."""
    if method not in _CLASSES:
        raise ValueError(f"method={method!r} must be one of {METHODS}")
    return _CLASSES[method](n_clusters, random_state, **kw)
