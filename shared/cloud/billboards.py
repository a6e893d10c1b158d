"""From clusters to billboards: which quads represent which triangles (pure numpy).

A billboard is a quad (4, 3) with corners in the order of uv (0,0), (1,0),
(1,1), (0,1), its front normal, and the triangles whose rendering becomes its
texture. Methods:

- cluster-based (kmeans / isodata / hierarchy): a minimum-volume box per
  cluster; by default (``crossed_triangles="best"``) each triangle goes to the
  best of the box's 1 to 3 planes and the planes per cluster are chosen by
  their measured error (:mod:`shared.cloud.planes`), and from a budget of
  ``trunk_pair_from`` the trunk is a crossed pair through its axis
  (:func:`trunk_pair`); the paper's variant gives
  a flat box one billboard in its mid-plane and a chunky one three mutually
  perpendicular crossed billboards through its centre, each baking the whole
  cluster (paper, 2.1);
- ``crossed2``: two crossed vertical planes for the whole plant (Fig. 1b);
- ``decoret``: greedy plane-space selection after Decoret et al. 2003;
- ``baseline``: the crude comparison of the quality report: seeded k-means of
  vertex positions into budget / 3 clusters, three PCA-aligned crossed quads
  each, every quad baking its whole cluster.
"""
from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

CLUSTER_METHODS = ("kmeans", "isodata", "hierarchy")
PLANE_METHODS = ("crossed2", "decoret", "baseline")
METHODS = CLUSTER_METHODS + PLANE_METHODS


@dataclass
class BillboardPlan:
    corners: np.ndarray    # (4, 3)
    normal: np.ndarray     # (3,)
    cluster: int
    triangles: np.ndarray  # (k,) triangle indices baked into this billboard
    depth: float           # half thickness of the slab the texture is baked from


def quad(center, u_axis, v_axis, hu: float, hv: float) -> np.ndarray:
    """(4, 3) corners of the rectangle centre +- hu * u +- hv * v, uv-ordered."""
    c, u, v = (np.asarray(a, np.float64) for a in (center, u_axis, v_axis))
    return np.stack([c - hu * u - hv * v, c + hu * u - hv * v, c + hu * u + hv * v, c - hu * u + hv * v])


def _tri_centroids(model) -> np.ndarray:
    return model.positions[model.triangles].mean(axis=1)


def billboards_for_box(box, cluster: int, triangles: np.ndarray, centroids: np.ndarray,
                       flat_threshold: float = 0.25, crossed_triangles: str = "all") -> list[BillboardPlan]:
    """One billboard for a flat box, three crossed ones otherwise.

    box : shared.cloud.boxes.OrientedBox, axes sorted by decreasing half extent.
    triangles : (k,) indices of the cluster's triangles; centroids : (T, 3) of all triangles.
    crossed_triangles : "all" bakes the whole cluster into each crossed plane (the paper's
        variant), "nearest" only the triangles nearest to that plane. (The default planner,
        "best", is :func:`best_plane_billboards`.)
    """
    if not 0.0 <= flat_threshold <= 1.0:
        raise ValueError(f"flat_threshold {flat_threshold!r} must be in [0, 1]")
    if crossed_triangles not in ("all", "nearest"):
        raise ValueError(f"crossed_triangles {crossed_triangles!r} must be 'all' or 'nearest'")
    a, h = box.axes, np.maximum(box.half_extents, 1e-4)
    # Keep normals right-handed with the quad's uv winding: n = u x v.
    if box.flatness < flat_threshold:
        n = np.cross(a[0], a[1])
        return [BillboardPlan(quad(box.center, a[0], a[1], h[0], h[1]), n, cluster, triangles, float(h[2]))]
    planes = [(0, 1, 2), (0, 2, 1), (1, 2, 0)]  # (u, v, normal axis)
    plans = []
    if crossed_triangles == "nearest" and len(triangles):
        local = np.abs((centroids[triangles] - box.center) @ a.T)  # distance to the plane normal to axis k
        nearest = np.argmin(local[:, [p[2] for p in planes]] / h[[p[2] for p in planes]], axis=1)
    for i, (iu, iv, ino) in enumerate(planes):
        n = np.cross(a[iu], a[iv])
        tris = triangles if crossed_triangles == "all" else triangles[nearest == i]
        if len(tris) == 0:
            continue
        plans.append(BillboardPlan(quad(box.center, a[iu], a[iv], h[iu], h[iv]), n, cluster, tris, float(h[ino])))
    return plans


def crossed_planes(model) -> list[BillboardPlan]:
    """The whole plant as two vertical planes crossed at its centre (paper, Fig. 1b)."""
    lo, hi = model.bounds()
    c = 0.5 * (lo + hi)
    half = 0.5 * (hi - lo)
    tris = np.arange(model.n_triangles)
    y = np.array([0.0, 1.0, 0.0])
    x = np.array([1.0, 0.0, 0.0])
    z = np.array([0.0, 0.0, 1.0])
    return [
        BillboardPlan(quad(c, x, y, half[0], half[1]), np.cross(x, y), 0, tris, float(half[2])),
        BillboardPlan(quad(c, -z, y, half[2], half[1]), np.cross(-z, y), 0, tris, float(half[0])),
    ]


def _fibonacci_directions(n: int) -> np.ndarray:
    """(n, 3) unit vectors spread over a hemisphere (a plane and its flip are the same plane)."""
    i = np.arange(n) + 0.5
    z = 1.0 - i / n
    r = np.sqrt(1.0 - z * z)
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([r * np.cos(phi), z, r * np.sin(phi)], 1)


def _plane_rect(points: np.ndarray, n: np.ndarray, offset: float):
    """Tight rectangle of ``points`` projected on the plane n.x = offset, axes from 2D PCA."""
    u = np.cross(n, [0.0, 1.0, 0.0] if abs(n[1]) < 0.9 else [1.0, 0.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    uv = np.stack([points @ u, points @ v], 1)
    cov = np.cov(uv.T) if len(uv) > 2 else np.eye(2)
    w, vec = np.linalg.eigh(cov)
    e0 = vec[:, 1]
    ua = e0[0] * u + e0[1] * v
    va = np.cross(n, ua)
    pu, pv = points @ ua, points @ va
    cu, cv = 0.5 * (pu.max() + pu.min()), 0.5 * (pv.max() + pv.min())
    center = n * offset + cu * ua + cv * va
    return center, ua, va, max(0.5 * (pu.max() - pu.min()), 1e-3), max(0.5 * (pv.max() - pv.min()), 1e-3)


def decoret_planes(model, n_billboards: int, epsilon: float | None = None, n_directions: int = 192,
                   random_state=None) -> list[BillboardPlan]:
    """Greedy plane selection in plane space (Decoret et al. 2003, simplified).

    Candidate planes are (direction, offset) pairs: directions on a hemisphere,
    offsets binned at ``epsilon``. A triangle is *valid* for a plane when all
    its vertices lie within ``epsilon``; each round takes the plane whose valid
    triangles have the largest total area, then removes them. Triangles left
    when the budget is spent go to the plane nearest to their centroid.
    """
    if n_billboards < 1:
        raise ValueError(f"n_billboards {n_billboards!r} must be >= 1")
    tri = model.positions[model.triangles].astype(np.float64)  # (T, 3, 3)
    diag = float(np.linalg.norm(np.ptp(model.positions, axis=0)))
    # Default slab: thin enough that the budget's planes cannot swallow the whole
    # plant (n planes x 2 eps ~ 1.2 diameters), within 0.5%..10% of its size.
    eps = epsilon if epsilon is not None else float(np.clip(0.6 * diag / n_billboards, 0.005 * diag, 0.1 * diag))
    if eps <= 0:
        raise ValueError(f"epsilon {epsilon!r} must be > 0")
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rng = np.random.default_rng(random_state)
    # Sub-sample triangles for the search; all of them are assigned at the end.
    sample = np.arange(len(tri)) if len(tri) <= 20000 else rng.choice(len(tri), 20000, replace=False)
    dirs = _fibonacci_directions(n_directions)
    d = np.einsum("tkc,dc->dtk", tri[sample], dirs)          # (D, S, 3) vertex offsets
    lo, hi = d.min(axis=2), d.max(axis=2)
    mid = 0.5 * (lo + hi)
    ok = (hi - lo) <= 2 * eps                                   # triangle fits in some slab
    nbins = int(np.ceil(2 * diag / eps)) + 2
    bins = np.clip(np.floor((mid + diag) / eps).astype(np.int64), 0, nbins - 1)
    flat_bins = (np.arange(len(dirs))[:, None] * nbins + bins).ravel()
    alive = np.ones(len(sample), bool)
    planes = []
    for _ in range(n_billboards):
        w = np.where(ok & alive[None], area[sample][None], 0.0)
        if w.sum() <= 0:
            break
        score = np.bincount(flat_bins, weights=w.ravel(), minlength=len(dirs) * nbins).reshape(len(dirs), nbins)
        # A slab of width 2 eps spans two bins: score neighbouring pairs.
        pair = score[:, :-1] + score[:, 1:]
        di, bi = np.unravel_index(np.argmax(pair), pair.shape)
        covered = alive & ok[di] & ((bins[di] == bi) | (bins[di] == bi + 1))
        offset = float(np.median(mid[di][covered])) if covered.any() else (bi + 1) * eps - diag
        planes.append((dirs[di], offset))
        alive &= ~covered
    # Each triangle goes to the first selected plane it is valid for (the greedy
    # order), the rest to the nearest plane. Nearest alone would hand later,
    # smaller planes' triangles to the big early planes passing near them.
    cent = tri.mean(axis=1)
    normals = np.array([p[0] for p in planes])
    offsets = np.array([p[1] for p in planes])
    vd = np.abs(np.einsum("tkc,pc->ptk", tri, normals) - offsets[:, None, None]).max(axis=2)  # (P, T)
    valid = vd <= eps
    dist = np.abs(cent @ normals.T - offsets[None])
    owner = np.where(valid.any(axis=0), np.argmax(valid, axis=0), np.argmin(dist, axis=1))
    plans = []
    for i, (n, off) in enumerate(planes):
        tris = np.flatnonzero(owner == i)
        if len(tris) == 0:
            continue
        pts = tri[tris].reshape(-1, 3)
        center, ua, va, hu, hv = _plane_rect(pts, n, off)
        plans.append(BillboardPlan(quad(center, ua, va, hu, hv), np.cross(ua, va), i, tris,
                                   float(max(dist[tris, i].max(), eps))))
    return plans


def baseline_planes(model, n_clusters: int, random_state=0) -> list[BillboardPlan]:
    """Three PCA-aligned crossed quads per k-means cluster of the vertices, each baking the whole cluster."""
    from scipy.cluster.vq import kmeans2

    pts = model.positions.astype(np.float64)
    k = min(n_clusters, len(pts))
    centres, vlabel = kmeans2(pts, k, minit="++", seed=random_state)
    labels = vlabel[model.triangles[:, 0]]
    plans = []
    for c in range(k):
        tris = np.flatnonzero(labels == c)
        if len(tris) == 0:
            continue
        p = pts[model.triangles[tris]].reshape(-1, 3)
        mu = p.mean(0)
        axes = np.linalg.eigh(np.cov((p - mu).T) + 1e-12 * np.eye(3))[1][:, ::-1].T
        axes[2] = np.cross(axes[0], axes[1])
        local = (p - mu) @ axes.T
        lo, hi = local.min(0), local.max(0)
        centre = mu + 0.5 * (lo + hi) @ axes
        h = np.maximum(0.5 * (hi - lo), 1e-4)
        for iu, iv, ino in ((0, 1, 2), (0, 2, 1), (1, 2, 0)):
            plans.append(BillboardPlan(quad(centre, axes[iu], axes[iv], h[iu], h[iv]),
                                       np.cross(axes[iu], axes[iv]), c, tris, float(h[ino])))
    return plans


def plan_billboards(model, method: str, n_billboards: int, random_state=0, flat_threshold: float = 0.25,
                    crossed_triangles: str = "best", box_method: str = "jitter",
                    refine: bool = True, texels: tuple[int, float] | None = None,
                    trunk_pair_from: int = 0, cluster_fractions=None) -> tuple[list[BillboardPlan], dict]:
    """Billboards for ``model`` within a budget of ``n_billboards``; returns (plans, info).
    ``refine``, ``texels``, ``trunk_pair_from``, ``cluster_fractions``: refinement of the
    default planner (``crossed_triangles="best"``), the atlas it has, the budget from which
    the trunk gets a crossed pair and the labellings tried, :func:`best_plane_billboards`."""
    if method not in METHODS:
        raise ValueError(f"method {method!r} must be one of {METHODS}")
    if not isinstance(n_billboards, (int, np.integer)) or n_billboards < 1:
        raise ValueError(f"n_billboards {n_billboards!r} must be a positive int")
    if model.n_triangles == 0:
        raise ValueError("model has no triangles")
    if method == "crossed2":
        return crossed_planes(model), {"n_clusters": 1}
    if method == "baseline":
        plans = baseline_planes(model, max(1, n_billboards // 3), random_state)
        return plans, {"n_clusters": len(plans) // 3}
    if method == "decoret":
        plans = decoret_planes(model, n_billboards, random_state=random_state)
        return plans, {"n_clusters": len(plans)}

    if crossed_triangles == "best":
        return best_plane_billboards(model, method, n_billboards, random_state, box_method, flat_threshold,
                                     cluster_fractions=cluster_fractions, refine=refine, texels=texels,
                                     trunk_pair_from=trunk_pair_from)
    from shared.cloud.boxes import fit_boxes
    from shared.cloud.clustering import make_clusterer

    centroids = _tri_centroids(model)
    k = n_billboards
    best = None
    for _ in range(6):
        est = make_clusterer(method, n_clusters=max(1, k), random_state=random_state).fit(model)
        labels = est.labels_
        # One point set per cluster: the vertices of its triangles.
        tri_v = model.triangles.reshape(-1)
        boxes = fit_boxes(model.positions[tri_v], np.repeat(labels, 3), method=box_method)
        plans = []
        for c, box in enumerate(boxes):
            tris = np.flatnonzero(labels == c)
            plans += billboards_for_box(box, c, tris, centroids, flat_threshold, crossed_triangles)
        if len(plans) <= n_billboards:
            if best is None or len(plans) > len(best[0]):
                best = (plans, {"n_clusters": int(est.n_clusters_), **({"level": int(est.level_)} if hasattr(est, "level_") else {})})
            if len(plans) >= 0.85 * n_billboards or k >= n_billboards:
                break
            k = int(k * min(2.0, n_billboards / max(len(plans), 1)) + 1)
        else:
            k = max(1, int(k * n_billboards / len(plans)))
    if best is None:  # even one cluster per group overshoots; keep the smallest
        best = (plans, {"n_clusters": int(est.n_clusters_)})
    return best


def _cluster_fits(vertices, tris, labels, box_method, flat_threshold):
    """(per-cluster triangle indices, per-cluster plane options) for one labelling.

    A single plane is offered only to a box flatter than ``flat_threshold``: a chunky
    cluster on one plane vanishes when seen along it, which the per-triangle error
    (measured against the planes on offer) does not see.
    """
    from shared.cloud.boxes import fit_boxes
    from shared.cloud.planes import cluster_options

    boxes = fit_boxes(vertices.reshape(-1, 3), np.repeat(labels, 3), method=box_method)
    members = [np.flatnonzero(labels == c) for c in range(len(boxes))]
    options = []
    for m, box in zip(members, boxes):
        opts = cluster_options(tris[m], box)
        if box.flatness >= flat_threshold and len(opts) > 1:
            opts = opts[1:]
        options.append(opts)
    return members, options


def plans_from_fits(vertices, members, fits, exclude: np.ndarray | None = None) -> list[BillboardPlan]:
    """One billboard per plane of each cluster's chosen :class:`PlaneFit`, baking only its own
    triangles; ``exclude`` (T,) bool: triangles baked elsewhere (the trunk's pair), and a plane
    left with none is not emitted."""
    from shared.cloud.boxes import plane_rectangle

    plans = []
    for c, (idx, fit) in enumerate(zip(members, fits)):
        for p in range(fit.n_planes):
            own = fit.owner == p
            tris = idx[own]
            if exclude is not None:
                tris = tris[~exclude[tris]]
                if len(tris) == 0:
                    continue
            pts = vertices[tris].reshape(-1, 3)
            center, u, v, hu, hv = plane_rectangle(pts, fit.normals[p], fit.offsets[p])
            depth = float(np.abs(pts @ fit.normals[p] - fit.offsets[p]).max())
            plans.append(BillboardPlan(quad(center, u, v, max(hu, 1e-4), max(hv, 1e-4)), np.cross(u, v), c, tris,
                                       max(depth, 1e-4)))
    return plans


def trunk_triangles(model) -> np.ndarray | None:
    """(k,) indices of the bark triangles of the branch with the most bark area (the trunk),
    or None for a plant without bark."""
    from shared.cloud.planes import triangle_areas

    bark = ~np.array([m.is_leaf for m in model.materials])[model.material]
    if bark.sum() < 3:
        return None
    area = triangle_areas(model.positions[model.triangles[bark]].astype(np.float64))
    per_branch = np.bincount(model.branch[bark], weights=area, minlength=model.n_branches)
    return np.flatnonzero(bark & (model.branch == int(np.argmax(per_branch))))


def trunk_pair(vertices: np.ndarray, triangles: np.ndarray, cluster: int) -> list[BillboardPlan]:
    """Two perpendicular billboards through a branch's axis, each baking all of its triangles.

    vertices : (T, 3, 3) of the whole plant; triangles : (k,) the branch's indices into them.
    A cylinder on one plane that holds its axis shows its full width only seen square on:
    |cos phi| of it from phi off the plane's normal, 2/pi on average, nothing edge on (a
    trunk thins below half its width from a third of the side views). Two perpendicular planes through the
    axis show max(|cos phi|, |sin phi|), 0.90 on average. Both hold the axis, so the branch
    is drawn in one place from every side: no ghost, which is why every other triangle is
    baked on one plane only. The second axis of the branch's spread is in the first plane,
    so a bent trunk keeps its bend there.
    """
    from shared.cloud.boxes import plane_rectangle

    tri = np.asarray(triangles, np.int64)
    if tri.ndim != 1 or len(tri) == 0:
        raise ValueError(f"triangles must be a non-empty (k,) index array, got shape {tri.shape}")
    pts = np.asarray(vertices, np.float64)[tri].reshape(-1, 3)
    centre = pts.mean(0)
    _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
    plans = []
    for normal in (vt[2], vt[1]):
        c, u, v, hu, hv = plane_rectangle(pts, normal, float(normal @ centre))
        depth = float(np.abs((pts - centre) @ normal).max())
        plans.append(BillboardPlan(quad(c, u, v, max(hu, 1e-4), max(hv, 1e-4)), np.cross(u, v), cluster, tri,
                                   max(depth, 1e-4)))
    return plans


# Labellings tried, as fractions of the budget (0: one cluster, the whole plant). Without
# refinement a cluster has at most 3 planes, so a third of the budget or more; with it the
# chains spend the budget on depth, and one cluster won on 8 of the 9 test models at 64
# quads (the fern, 14 fronds, took the third); half and more never won.
FIRST_FRACTIONS = (1 / 3, 1 / 2, 2 / 3, 1.0)
REFINED_FRACTIONS = (0.0, 1 / 3)
# From a budget of CLUSTERS_BESIDE_SLABS_FROM, beside slab candidates (server.bake.select),
# the planner offers the branch hierarchy's clusters only: its one-cluster layers are the
# kind of plan the slabs are (the whole plant on planes across the crown), and with that many
# planes the slabs are the better of the two: at 64, 128 and 256 quads the one-cluster
# layers won none of the 9 models' choices (the birch at 64: 0.718 against the slabs' 0.716
# in the full metric), while the clusters are what the fern's 14 fronds need. On the
# 111k-triangle oak the one-cluster labelling costs 1.3 s of the planner's 2.9. Below, with
# 1 to 4 planes a family, the slabs are coarse: there the one-cluster layers won 18 of the
# 27 choices at 8, 16 and 32 quads, by up to 0.05.
CLUSTERS_BESIDE_SLABS = (1 / 3,)
CLUSTERS_BESIDE_SLABS_FROM = 64


# The fraction of an atlas the shelf packer (server.bake.atlas.layout) fills with rectangles.
PACKED_FILL = 0.7


def texel_error(tris, plans: list[BillboardPlan], texels: tuple[int, float]) -> float:
    """The error the atlas adds: every leaf edge moves by up to a texel, half a texel
    where the bake rasterises it and half where the draw samples it, which costs as a
    depth offset of one texel would (:mod:`shared.cloud.planes`); the texel's size is
    what the plans' rectangles leave of the atlas at most at the target density.

    tris : shared.cloud.planes.Triangles of the whole plant; texels : (atlas texels, texels per metre wanted).
    """
    capacity, target = float(texels[0]), float(texels[1])
    if capacity <= 0 or target <= 0:
        raise ValueError(f"texels {texels!r} must be positive (atlas texels, texels per metre)")
    area = sum(float(np.linalg.norm(np.cross(p.corners[1] - p.corners[0], p.corners[3] - p.corners[0]))) for p in plans)
    density = min(target, float(np.sqrt(PACKED_FILL * capacity / max(area, 1e-12))))
    return float(tris.depth_weight.sum()) / density


# One plant's _plant_triangles while it lives: the planner and each slab candidate of one
# build ask for the same (0.07 s for 111k triangles, and the derived arrays once).
_PLANT_TRIANGLES: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _plant_triangles(model, n_billboards: int, trunk_pair_from: int):
    """(vertices (T, 3, 3), :class:`shared.cloud.planes.Triangles`, the trunk's indices or None,
    (T,) bool of the triangles the layers leave out or None, the budget left to the layers).
    Shared between callers, read-only; a model must not change while it is planned."""
    key = (int(n_billboards), int(trunk_pair_from))
    cached = _PLANT_TRIANGLES.get(model)
    if cached is not None and cached[0] == key:
        return cached[1]
    value = _compute_plant_triangles(model, n_billboards, trunk_pair_from)
    for a in (value[0], value[2], value[3], value[1].area, value[1].normal, value[1].centroid, value[1].size,
              value[1].axis):
        if a is not None:
            a.setflags(write=False)  # shared: a caller that writes would change every later plan
    _PLANT_TRIANGLES[model] = (key, value)  # one budget at a time is what a build asks for
    return value


def _compute_plant_triangles(model, n_billboards: int, trunk_pair_from: int):
    from shared.cloud.planes import leaf_groups, triangles_of

    vertices = model.positions[model.triangles].astype(np.float64)
    is_leaf = np.array([m.is_leaf for m in model.materials])[model.material]
    axis = np.where(is_leaf[:, None], 0.0, model.axis[model.branch])
    tris = triangles_of(vertices, leaf_groups(model.triangles, len(model.positions)), axis)
    trunk = trunk_triangles(model) if trunk_pair_from and n_billboards >= max(trunk_pair_from, 3) else None
    exclude = None
    if trunk is not None:
        # The labellings still cluster every triangle; the trunk's weigh nothing in their
        # errors and plane fits, and their planes leave them out.
        tris.area[trunk] = 0.0
        exclude = np.zeros(len(tris), bool)
        exclude[trunk] = True
        n_billboards -= 2
    return vertices, tris, trunk, exclude, n_billboards


def slab_billboards(model, n_billboards: int, families: str, trunk_pair_from: int = 0):
    """The whole plant on families of parallel slabs (:mod:`shared.cloud.slabs`; ``families``
    a name of :data:`shared.cloud.slabs.FAMILIES`), every triangle on its best plane, and the
    trunk a crossed pair from a budget of ``trunk_pair_from`` as :func:`best_plane_billboards`
    has it; returns (plans, info)."""
    from shared.cloud.slabs import family_directions, slab_fit

    if not isinstance(n_billboards, (int, np.integer)) or n_billboards < 1:
        raise ValueError(f"n_billboards {n_billboards!r} must be a positive int")
    directions = family_directions(families)
    vertices, tris, trunk, exclude, n_left = _plant_triangles(model, n_billboards, trunk_pair_from)
    fit = slab_fit(tris, directions, max(1, n_left))
    members = [np.arange(len(tris))]
    plans = plans_from_fits(vertices, members, [fit], exclude)
    if trunk is not None:
        plans += trunk_pair(vertices, trunk, 1)
    total = max(float(tris.area.sum()), 1e-30)
    return plans, {"n_clusters": 1, "plane_error": float(fit.error / total), "refined": False,
                   "slabs": families, "trunk_pair": trunk is not None}


def best_plane_billboards(model, method: str, n_billboards: int, random_state=0, box_method: str = "jitter",
                          flat_threshold: float = 0.25, cluster_fractions=None, refine: bool = True,
                          texels: tuple[int, float] | None = None, trunk_pair_from: int = 0):
    """Cluster, then put every triangle on the best of its cluster's 1 to 3 planes
    (:mod:`shared.cloud.planes`), the planes per cluster chosen by the error they
    save (one plane only for a box flatter than ``flat_threshold``). With ``refine``
    the quads left go to more planes where the error is largest (:mod:`shared.cloud.refine`).
    Tried with as many clusters as each of ``cluster_fractions`` of the budget (default
    :data:`REFINED_FRACTIONS` or :data:`FIRST_FRACTIONS`); the labelling with the least
    error wins. With ``texels`` (atlas texels, texels per metre wanted) the error includes
    the atlas's (:func:`texel_error`), and a labelling's refinement is kept only where it
    lowers that sum: layers that span the crown need more texels than the atlas holds.
    From a budget of ``trunk_pair_from`` (0: never) the trunk takes two of the quads, a
    crossed pair through its axis (:func:`trunk_pair`), and the rest plan without it."""
    from shared.cloud.clustering import make_clusterer
    from shared.cloud.planes import allocate
    from shared.cloud.refine import polish, refine_allocation

    vertices, tris, trunk, exclude, n_billboards = _plant_triangles(model, n_billboards, trunk_pair_from)
    total = max(float(tris.area.sum()), 1e-30)  # errors are reported per unit of area (none: a bare trunk)
    if cluster_fractions is None:
        cluster_fractions = REFINED_FRACTIONS if refine else FIRST_FRACTIONS
    best = None
    for k in sorted({max(1, int(round(f * n_billboards))) for f in cluster_fractions}):
        est = make_clusterer(method, n_clusters=k, random_state=random_state).fit(model)
        if est.n_clusters_ > n_billboards:
            continue
        members, options = _cluster_fits(vertices, tris, est.labels_, box_method, flat_threshold)
        if sum(o[0].n_planes for o in options) > n_billboards:
            continue
        choice = allocate(options, n_billboards)
        fits = [opts[j] for opts, j in zip(options, choice)]
        first = sum(f.error for f in fits)
        tried = [(first, fits, False)]
        if refine:
            refined, error = refine_allocation([tris[m] for m in members], options, choice, n_billboards)
            if error < first:
                tried.append((error, refined, True))
        for error, fits, refined in tried:
            tex = texel_error(tris, plans_from_fits(vertices, members, fits, exclude), texels) if texels else 0.0
            if best is None or error + tex < best[0]:
                info = {"n_clusters": int(est.n_clusters_), "plane_error": float(error / total),
                        "first_error": float(first / total), "refined": refined,
                        **({"texel_error": tex / total} if texels else {}),
                        **({"level": int(est.level_)} if hasattr(est, "level_") else {})}
                best = (error + tex, members, fits, info)
    if best is None:
        raise ValueError(f"method {method!r} makes more clusters than the budget of {n_billboards}")
    _, members, fits, info = best
    if info["refined"]:
        fits, error = polish([tris[m] for m in members], fits)
        info["plane_error"] = float(error / total)
    plans = plans_from_fits(vertices, members, fits, exclude)
    if trunk is not None:
        plans += trunk_pair(vertices, trunk, len(members))
    info["trunk_pair"] = trunk is not None
    return plans, info
