"""Standard k-means on the model's vertices (paper Fig. 1c baseline), and the seeding and
Lloyd iterations that isodata and the hierarchy clusterer reuse."""
from __future__ import annotations

import math

import numpy as np

from shared.cloud.clustering.base import Clusterer, _check_float, _check_int
from shared.cloud.clustering.distances import _nearest, _sq_dists
from shared.cloud.clustering.points import (_model_vertices, _sample, _triangle_centroids, _triangle_labels,
                                            _weighted_sums)
from shared.plant.model import PlantModel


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


class KMeansClustering(Clusterer):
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
    ``inertia_`` holds the summed squared distance of the fitted vertices to
    their centres.
    """

    def __init__(self, n_clusters: int = 8, random_state=None, *, max_iter: int = 100, tol: float = 1e-4,
                 n_init: int = 1, max_samples: int | None = 20000):
        self.max_iter = max_iter
        self.tol = tol
        self.n_init = n_init
        self.max_samples = max_samples
        super().__init__(n_clusters, random_state)

    def _validate(self) -> None:
        super()._validate()
        _check_int("max_iter", self.max_iter, 1)
        _check_float("tol", self.tol, 0.0)
        _check_int("n_init", self.n_init, 1)
        if self.max_samples is not None:
            _check_int("max_samples", self.max_samples, 1)

    def _fit(self, model: PlantModel, rng: np.random.Generator) -> np.ndarray:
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

        self.inertia_ = best_inertia
        return _triangle_labels(model.triangles, vlabels, tie_cost)
