"""The clusterers' shared base class: configuration checks, the fit prologue and the result arrays."""
from __future__ import annotations

import math
import numbers
from typing import Self

import numpy as np

from shared.cloud.clustering.points import _triangle_centroids, _weighted_sums
from shared.plant.model import PlantModel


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


class Clusterer:
    """Base of the clusterers, in scikit-learn estimator style.

    The configuration is given to ``__init__`` and checked there, and again by
    ``fit`` (an attribute may have been changed in between).  ``fit(model)``
    checks the model, calls the subclass's ``_fit(model, rng)`` for one label
    per triangle and returns ``self`` with

    * ``labels_`` -- (T,) int32, 0 .. n_clusters_-1, the labels renumbered in
      their order with unused ones dropped, so every value is used;
    * ``n_clusters_`` -- clusters found;
    * ``cluster_centers_`` -- (n_clusters_, 3) mean of the corners of each
      cluster's triangles.

    Subclasses set their own configuration before calling
    ``super().__init__`` and extend ``_validate``.
    """

    def __init__(self, n_clusters: int = 8, random_state=None):
        self.n_clusters = n_clusters
        self.random_state = random_state
        self._validate()

    def _validate(self) -> None:
        _check_int("n_clusters", self.n_clusters, 1)
        _check_random_state(self.random_state)

    def fit(self, model: PlantModel) -> Self:
        self._validate()
        _check_model(model)
        tri_labels = self._fit(model, _rng(self.random_state))
        _, inverse = np.unique(tri_labels, return_inverse=True)
        labels = inverse.astype(np.int32).ravel()
        k = int(labels.max()) + 1
        centroid = _triangle_centroids(model)
        counts = np.bincount(labels, minlength=k)
        self.labels_ = labels
        self.n_clusters_ = k
        self.cluster_centers_ = _weighted_sums(labels, centroid, k) / counts[:, None]
        return self

    def _fit(self, model: PlantModel, rng: np.random.Generator) -> np.ndarray:
        """(T,) int label of each triangle of a checked model; any values, they are renumbered."""
        raise NotImplementedError
