"""Tests for shared.cloud.clustering: k-means, isodata and hierarchy clusterers of plant
triangles (paper sec. 2)."""
from pathlib import Path

import numpy as np
import pytest

from shared.cloud.clustering import (METHODS, HierarchyClustering, IsodataClustering, KMeansClustering, cluster_extents,
                               make_clusterer)
from shared.plant.generator import generate
from shared.plant.importer import load_model
from shared.plant.model import BARK, Material, PlantModel

EZ_TREE = Path(__file__).resolve().parents[4] / "shared" / "models" / "ez-tree"

# n_clusters_ may miss the request by this much (vertex methods can lose a
# cluster whose vertices never form a triangle majority).  Measured: all three
# methods hit 8, 32 and 64 exactly on oak and spruce.
COUNT_TOL = 0.1


def count_ok(got: int, want: int) -> bool:
    return abs(got - want) <= max(1, round(COUNT_TOL * want))


@pytest.fixture(scope="module")
def models():
    return {
        "oak": generate("oak", detail=0.3),
        "spruce": generate("spruce"),
        "fern": generate("fern"),
        "hazel": generate("hazel"),
    }


@pytest.fixture(scope="module")
def ez_oak():
    path = EZ_TREE / "oak_large.obj"
    if not path.is_file():
        pytest.skip(f"ez-tree test models not found at {EZ_TREE}")
    return load_model(path)


def tiny(parent=(-1, 0, 0, 2), tri_branch=(0, 0, 1, 2, 3), n_tri=None):
    """A small model; triangles spread out at random."""
    tex = np.full((4, 4, 4), 255, np.uint8)
    n = len(tri_branch)
    pos = np.random.default_rng(0).normal(size=(3 * n, 3))
    return PlantModel.from_unordered(
        positions=pos, normals=np.tile([0, 1, 0], (3 * n, 1)), uvs=np.zeros((3 * n, 2)),
        triangles=np.arange(3 * n).reshape(n, 3), material=np.zeros(n),
        branch=np.array(tri_branch, dtype=np.int64), parent=np.array(parent),
        base=np.zeros((len(parent), 3)), axis=np.tile([0, 1, 0], (len(parent), 1)),
        materials=(Material("bark", BARK, tex),),
    )


def assert_partition(model, c, requested):
    labels = c.labels_
    assert isinstance(labels, np.ndarray) and labels.dtype == np.int32
    assert labels.shape == (model.n_triangles,)
    assert 1 <= c.n_clusters_ <= requested
    assert labels.min() == 0 and labels.max() == c.n_clusters_ - 1
    sizes = np.bincount(labels, minlength=c.n_clusters_)
    assert np.all(sizes > 0), "empty cluster"
    assert c.cluster_centers_.shape == (c.n_clusters_, 3) and np.all(np.isfinite(c.cluster_centers_))
    # Centres are the means of the clusters' triangle centroids.
    centroid = model.positions[model.triangles].astype(np.float64).mean(1)
    for lab in (0, c.n_clusters_ - 1):
        np.testing.assert_allclose(c.cluster_centers_[lab], centroid[labels == lab].mean(0), atol=1e-6)


def thinness(model, labels) -> float:
    """Mean over clusters of 3rd / 1st principal extent."""
    ext = cluster_extents(model, labels)
    return float(np.mean(ext[:, 2] / ext[:, 0]))


def principal_extents(points):
    w = np.linalg.eigvalsh(np.cov(np.asarray(points, np.float64).T, bias=True))
    return np.sqrt(np.clip(w[::-1], 0, None))


# ---- every triangle in exactly one cluster ------------------------------------------
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("name", ["oak", "spruce", "fern", "hazel"])
def test_every_triangle_in_exactly_one_cluster(models, name, method):
    m = models[name]
    c = make_clusterer(method, 32, random_state=0).fit(m)
    assert_partition(m, c, 32)


@pytest.mark.parametrize("method", METHODS)
def test_every_triangle_in_one_cluster_ez_tree_import(ez_oak, method):
    c = make_clusterer(method, 24, random_state=0).fit(ez_oak)
    assert_partition(ez_oak, c, 24)
    assert count_ok(c.n_clusters_, 24)


@pytest.mark.parametrize("method", METHODS)
def test_more_clusters_than_possible_gives_fewer_not_empty(method):
    m = tiny()
    c = make_clusterer(method, 50, random_state=0).fit(m)
    assert_partition(m, c, 50)
    assert c.n_clusters_ <= m.n_triangles


@pytest.mark.parametrize("method", METHODS)
def test_one_cluster_is_everything(models, method):
    c = make_clusterer(method, 1, random_state=0).fit(models["hazel"])
    assert c.n_clusters_ == 1 and np.all(c.labels_ == 0)


# ---- determinism ---------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
def test_deterministic_given_random_state(models, method):
    m = models["oak"]
    a = make_clusterer(method, 32, random_state=7).fit(m)
    b = make_clusterer(method, 32, random_state=7).fit(m)
    assert np.array_equal(a.labels_, b.labels_)
    assert np.array_equal(a.cluster_centers_, b.cluster_centers_)
    # Generator seeds work too and are reproducible.
    g1 = make_clusterer(method, 32, random_state=np.random.default_rng(3)).fit(m)
    g2 = make_clusterer(method, 32, random_state=np.random.default_rng(3)).fit(m)
    assert np.array_equal(g1.labels_, g2.labels_)


@pytest.mark.parametrize("k", [8, 64])
def test_kmeans_triangles_sit_in_the_nearest_cluster(models, k):
    # Triangles take their corners' majority label, so nearly every triangle's
    # centroid is nearest to its own cluster's centre (measured 0.96-0.98 on oak).
    m = models["oak"]
    c = KMeansClustering(k, random_state=0).fit(m)
    centroid = m.positions[m.triangles].astype(np.float64).mean(1)
    nearest = np.argmin(((centroid[:, None, :] - c.cluster_centers_[None]) ** 2).sum(2), 1)
    assert np.mean(nearest == c.labels_) > 0.9


def test_random_state_matters_for_kmeans(models):
    m = models["oak"]
    a = KMeansClustering(32, random_state=1).fit(m)
    b = KMeansClustering(32, random_state=2).fit(m)
    assert not np.array_equal(a.labels_, b.labels_)


# ---- cluster count -----------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("k", [8, 32, 64])
def test_count_close_to_request(models, method, k):
    for name in ("oak", "spruce"):
        c = make_clusterer(method, k, random_state=0).fit(models[name])
        assert count_ok(c.n_clusters_, k), (name, c.n_clusters_, k)


def test_hierarchy_count_is_capped_by_the_branches(models):
    # The fern's 14 stems have no sub-branches: 14 clusters at most, none empty.
    fern = models["fern"]
    assert fern.n_branches == 14 and np.all(fern.parent == -1)
    c = HierarchyClustering(64, random_state=0).fit(fern)
    assert c.n_clusters_ == 14 and c.level_ == 0
    for lab, bs in enumerate(c.cluster_branches_):
        s, e = fern.branch_range(bs[0])
        assert np.all(c.labels_[s:e] == lab)


# ---- hierarchy structure ---------------------------------------------------------------------
def check_hierarchy_clusters(model, c):
    """Own clusters are exactly a branch's own triangles; sub-tree clusters are the
    union of complete sub-trees of siblings, each a contiguous triangle range."""
    labels = c.labels_
    assert len(c.cluster_branches_) == c.n_clusters_ == len(c.cluster_subtree_)
    for lab, (bs, sub) in enumerate(zip(c.cluster_branches_, c.cluster_subtree_)):
        members = np.flatnonzero(labels == lab)
        if not sub:
            assert len(bs) == 1
            s, e = model.branch_range(bs[0], subtree=False)
            assert np.array_equal(members, np.arange(s, e))
            continue
        assert len({int(model.parent[b]) for b in bs}) == 1, "a group mixes sub-trees of different parents"
        expect = []
        for b in bs:
            s, e = model.branch_range(b)
            assert e > s
            assert np.all(labels[s:e] == lab), "a sub-tree is split across clusters"
            expect.append(np.arange(s, e))
        assert np.array_equal(members, np.sort(np.concatenate(expect)))


@pytest.mark.parametrize("k", [8, 32, 64])
def test_hierarchy_clusters_follow_the_branches(models, ez_oak, k):
    for m in (*models.values(), ez_oak):
        c = HierarchyClustering(k, random_state=0).fit(m)
        check_hierarchy_clusters(m, c)


def test_hierarchy_level_covers_whole_subtrees(models):
    spruce = models["spruce"]
    assert spruce.counts()["branches_by_level"][1] == 96
    c = HierarchyClustering(64, random_state=0).fit(spruce)
    # Level 1 (trunk + 96 sub-trees = 97) is closer to 64 than level 0 (1).
    assert c.level_ == 1 and c.n_clusters_ == 64
    for b in np.flatnonzero(spruce.level == 1):
        s, e = spruce.branch_range(b)
        assert len(np.unique(c.labels_[s:e])) == 1, f"level-1 sub-tree {b} is split"
    s, e = spruce.branch_range(0, subtree=False)
    assert len(np.unique(c.labels_[s:e])) == 1 and not np.isin(c.labels_[s:e], c.labels_[e:]).any()


def test_hierarchy_groups_siblings_spatially(models):
    # Budget 32 on a spruce with 96 level-1 branches: the trunk plus 31 groups of
    # neighbouring level-1 sub-trees.  The groups are a Voronoi partition of the
    # sub-tree centroids: each sub-tree is nearest to its own group's mean.
    spruce = models["spruce"]
    c = HierarchyClustering(32, random_state=0).fit(spruce)
    assert c.n_clusters_ == 32
    assert c.cluster_branches_[0] == (0,) and not c.cluster_subtree_[0]
    groups = [bs for bs, sub in zip(c.cluster_branches_, c.cluster_subtree_) if sub]
    assert sorted(b for g in groups for b in g) == list(np.flatnonzero(spruce.level == 1))
    centroid = spruce.positions[spruce.triangles].astype(np.float64).mean(1)
    sub_c = {b: centroid[slice(*spruce.branch_range(b))].mean(0) for g in groups for b in g}
    means = np.array([np.mean([sub_c[b] for b in g], 0) for g in groups])
    for gi, g in enumerate(groups):
        for b in g:
            assert np.argmin(((means - sub_c[b]) ** 2).sum(1)) == gi
    # ...and so much tighter than the tree: mean group radius under a tenth of the height.
    height = np.ptp(spruce.positions[:, 1])
    radius = np.mean([np.max(np.linalg.norm([sub_c[b] - means[gi] for b in g], axis=1))
                      for gi, g in enumerate(groups)])
    assert radius < 0.1 * height


@pytest.mark.parametrize("k", [32, 64])
def test_hierarchy_trunk_cluster_is_elongated(models, ez_oak, k):
    for m in (models["oak"], models["spruce"], ez_oak):
        c = HierarchyClustering(k, random_state=0).fit(m)
        trunk = [lab for lab, (bs, sub) in enumerate(zip(c.cluster_branches_, c.cluster_subtree_))
                 if not sub and bs == (0,)]
        assert len(trunk) == 1, "the trunk's own triangles should be a cluster"
        tris = m.triangles[c.labels_ == trunk[0]]
        ext = principal_extents(m.positions[tris.ravel()])
        assert ext[0] / ext[1] > 3, ext


def test_hierarchy_multiple_roots(models):
    hazel = models["hazel"]
    assert (hazel.parent == -1).sum() == 7
    c = HierarchyClustering(7, random_state=0).fit(hazel)
    assert c.level_ == 0 and c.n_clusters_ == 7
    assert sorted(bs[0] for bs in c.cluster_branches_) == list(np.flatnonzero(hazel.parent == -1))
    fern = models["fern"]
    c = HierarchyClustering(5, random_state=0).fit(fern)  # 14 stems grouped into 5
    assert c.n_clusters_ == 5 and all(c.cluster_subtree_)
    check_hierarchy_clusters(fern, c)


def test_hierarchy_branches_without_own_triangles_make_no_empty_cluster():
    # Branch 1 has no own triangles (only its children 2 and 3 do); branch 4 has none at all.
    m = tiny(parent=(-1, 0, 1, 1, 0), tri_branch=(0, 2, 2, 3, 3))
    for k in range(1, 8):
        c = HierarchyClustering(k, random_state=0).fit(m)
        assert_partition(m, c, k)
        check_hierarchy_clusters(m, c)
        assert all(len(bs) for bs in c.cluster_branches_)
    assert HierarchyClustering(10).fit(m).n_clusters_ == 3  # branches 0, 2, 3


# ---- isodata ---------------------------------------------------------------------------------
@pytest.mark.parametrize("k", [32, 64])
def test_isodata_clusters_are_thinner_than_kmeans(models, k):
    # Measured on oak (detail 0.3): isodata about 0.28-0.32, k-means about 0.58-0.65.
    m = models["oak"]
    iso = IsodataClustering(k, random_state=0).fit(m)
    km = KMeansClustering(iso.n_clusters_, random_state=0).fit(m)
    assert iso.n_clusters_ == km.n_clusters_
    t_iso, t_km = thinness(m, iso.labels_), thinness(m, km.labels_)
    assert t_iso < 0.75 * t_km, (t_iso, t_km)


def test_isodata_flatness_is_what_makes_clusters_thin(models):
    m = models["oak"]
    flat = thinness(m, IsodataClustering(32, random_state=0).fit(m).labels_)
    round_ = thinness(m, IsodataClustering(32, random_state=0, flatness=0.0).fit(m).labels_)
    assert flat < round_


def test_isodata_exposes_threshold(models):
    m = models["oak"]
    c = IsodataClustering(16, random_state=0, thickness=0.02).fit(m)
    diag = np.linalg.norm(np.ptp(m.positions[np.unique(m.triangles)], axis=0))
    assert c.threshold_ == pytest.approx(0.02 * diag, rel=1e-5)
    assert c.n_rounds_ >= 1


# ---- parameters --------------------------------------------------------------------------------
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "8", None])
def test_bad_n_clusters(method, bad):
    with pytest.raises(ValueError, match="n_clusters"):
        make_clusterer(method, bad)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("bad", [-1, 1.5, "seed"])
def test_bad_random_state(method, bad):
    with pytest.raises(ValueError, match="random_state"):
        make_clusterer(method, 8, random_state=bad)


@pytest.mark.parametrize("kw, name", [
    (dict(thickness=0.0), "thickness"), (dict(thickness=float("nan")), "thickness"),
    (dict(flatness=-1.0), "flatness"), (dict(split_axis=4), "split_axis"), (dict(split_axis=0), "split_axis"),
    (dict(max_rounds=0), "max_rounds"), (dict(min_size=0), "min_size"), (dict(tol=2.0), "tol"),
    (dict(max_samples=0), "max_samples"),
])
def test_bad_isodata_parameters(kw, name):
    with pytest.raises(ValueError, match=name):
        IsodataClustering(8, **kw)


@pytest.mark.parametrize("kw, name", [(dict(max_iter=0), "max_iter"), (dict(tol=-1.0), "tol"),
                                      (dict(n_init=0), "n_init"), (dict(max_samples=-5), "max_samples")])
def test_bad_kmeans_parameters(kw, name):
    with pytest.raises(ValueError, match=name):
        KMeansClustering(8, **kw)


def test_bad_parameter_set_after_init_is_caught_by_fit(models):
    c = KMeansClustering(8)
    c.n_clusters = 0
    with pytest.raises(ValueError, match="n_clusters=0"):
        c.fit(models["fern"])


def test_bad_method_and_bad_models():
    with pytest.raises(ValueError, match="'spectral'"):
        make_clusterer("spectral", 8)
    empty = tiny(parent=(-1,), tri_branch=())
    assert empty.n_triangles == 0
    for method in METHODS:
        with pytest.raises(ValueError, match="no triangles"):
            make_clusterer(method, 8).fit(empty)
        with pytest.raises(TypeError, match="PlantModel"):
            make_clusterer(method, 8).fit(np.zeros((10, 3)))


def test_make_clusterer_passes_options():
    c = make_clusterer("isodata", 12, random_state=3, flatness=2.0)
    assert isinstance(c, IsodataClustering) and (c.n_clusters, c.random_state, c.flatness) == (12, 3, 2.0)
    assert isinstance(make_clusterer("kmeans", 4), KMeansClustering)
    assert isinstance(make_clusterer("hierarchy", 4), HierarchyClustering)
    assert METHODS == ("kmeans", "isodata", "hierarchy")
    with pytest.raises(TypeError):
        make_clusterer("hierarchy", 4, flatness=2.0)
