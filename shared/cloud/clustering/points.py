"""The model's points as the clusterers see them: used vertices, triangle corners, per-label sums.

Shapes: V vertices, T triangles, K labels.
"""
from __future__ import annotations

import numpy as np

from shared.plant.model import PlantModel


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
