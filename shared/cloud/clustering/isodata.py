"""Isodata with split and merge, modified so the clusters come out flat and thin instead of compact."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from shared.cloud.clustering.base import Clusterer, _check_float, _check_int
from shared.cloud.clustering.distances import _affine_argmin, _block_rows
from shared.cloud.clustering.kmeans import _kmeans_pp, _lloyd
from shared.cloud.clustering.moments import _moments, _shapes
from shared.cloud.clustering.points import _model_vertices, _sample, _triangle_centroids, _triangle_labels
from shared.plant.model import PlantModel

_PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))  # upper triangle of a 3x3 matrix
_PAIR_I = [i for i, _ in _PAIRS]
_PAIR_J = [j for _, j in _PAIRS]


# ---- isodata -------------------------------------------------------------------------
class IsodataClustering(Clusterer):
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
        self.thickness = thickness
        self.flatness = flatness
        self.split_axis = split_axis
        self.max_rounds = max_rounds
        self.assign_iter = assign_iter
        self.min_size = min_size
        self.neighbours = neighbours
        self.tol = tol
        self.max_samples = max_samples
        super().__init__(n_clusters, random_state)

    def _validate(self) -> None:
        super()._validate()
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

    def _fit(self, model: PlantModel, rng: np.random.Generator) -> np.ndarray:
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

        self.threshold_ = limit
        return _triangle_labels(model.triangles, vlabels, tie_cost)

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
