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

Modules: :mod:`.base` (the :class:`Clusterer` base class and parameter
checks), :mod:`.points` (vertices, triangle corners, vertex to triangle
labels), :mod:`.distances` (blocked distance products), :mod:`.moments`
(cluster shapes), one module per clusterer and :mod:`.factory`.  Names with a
leading underscore are private to the package.
"""
from shared.cloud.clustering.base import Clusterer
from shared.cloud.clustering.factory import METHODS, make_clusterer
from shared.cloud.clustering.hierarchy import HierarchyClustering
from shared.cloud.clustering.isodata import IsodataClustering
from shared.cloud.clustering.kmeans import KMeansClustering
from shared.cloud.clustering.moments import cluster_extents

__all__ = [
    "METHODS", "Clusterer", "KMeansClustering", "IsodataClustering", "HierarchyClustering", "make_clusterer",
    "cluster_extents",
]
