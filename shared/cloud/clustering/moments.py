"""Cluster shapes from summed moments: means, principal extents and axes.

Moments add up, so the shape of a union of clusters is exact from the sums
of theirs (isodata's merge test relies on that).
"""
from __future__ import annotations

import numpy as np

from shared.cloud.clustering.points import _weighted_sums
from shared.plant.model import PlantModel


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
