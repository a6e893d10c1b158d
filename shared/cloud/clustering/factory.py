"""Clusterers by name."""
from __future__ import annotations

from shared.cloud.clustering.hierarchy import HierarchyClustering
from shared.cloud.clustering.isodata import IsodataClustering
from shared.cloud.clustering.kmeans import KMeansClustering

METHODS = ("kmeans", "isodata", "hierarchy")

_CLASSES = {"kmeans": KMeansClustering, "isodata": IsodataClustering, "hierarchy": HierarchyClustering}


def make_clusterer(method: str, n_clusters: int, random_state=None, **kw):
    """A clusterer by name (one of :data:`METHODS`); ``kw`` go to its constructor."""
    if method not in _CLASSES:
        raise ValueError(f"method={method!r} must be one of {METHODS}")
    return _CLASSES[method](n_clusters, random_state, **kw)
