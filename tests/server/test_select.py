import numpy as np
import pytest

from server.bake.cloud_baker import build_cloud, candidate_plans, plan_cloud
from server.bake.select import CoverageViews, moved_geometry, select_plans, selection_views
from server.metric import compare, compare_coverage
from shared.cloud.billboards import BillboardPlan, plan_billboards, quad
from shared.cloud.params import build_params
from shared.plant.generator import generate


def one_flat_plane(model) -> list[BillboardPlan]:
    """Every triangle on one horizontal plane through the plant's centre: nothing from the side."""
    lo, hi = model.bounds()
    c, h = 0.5 * (lo + hi), 0.5 * (hi - lo)
    corners = quad(c, [1.0, 0, 0], [0, 0, -1.0], h[0], h[2])
    return [BillboardPlan(corners, np.array([0, 1.0, 0]), 0, np.arange(model.n_triangles), float(h[1]))]


def test_the_plan_that_looks_like_the_plant_is_kept_in_either_order(gl_ctx):
    m = generate("hazel", seed=1, detail=0.5)
    good, info = plan_billboards(m, "hierarchy", 16)
    bad = one_flat_plane(m)
    for cands in ([("good", good, info), ("flat", bad, {})], [("flat", bad, {}), ("good", good, info)]):
        plans, chosen = select_plans(gl_ctx, m, cands, True, 1.15)
        assert chosen["selected"] == "good" and plans is good
        scores = chosen["candidates"]
        assert scores["good"]["iou"] > scores["flat"]["iou"] + 0.2
        assert scores["flat"]["quads"] == 1 and scores["good"]["quads"] == len(good)
    plans, chosen = select_plans(gl_ctx, m, [("flat", bad, {})], True, 1.0)
    assert chosen["selected"] == "flat" and "candidates" not in chosen
    with pytest.raises(ValueError, match="at least one"):
        select_plans(gl_ctx, m, [], True, 1.0)


def test_moved_geometry_lies_on_its_planes():
    m = generate("hazel", seed=1, detail=0.5)
    plans = one_flat_plane(m)
    verts, per_material = moved_geometry(m, plans, True, 1.0)
    assert np.allclose(verts[:, 1], plans[0].corners[0, 1], atol=1e-5)
    assert sum(len(t) for t in per_material) == m.n_triangles
    kept, _ = moved_geometry(m, plans, False, 1.0, onto_planes=False)
    assert np.ptp(kept[:, 1]) > 0.5  # left where they are
    # one kind of material at a time: the leaves onto the plane, the bark where it is
    leaves, per = moved_geometry(m, plans, False, 1.0, onto_planes=("leaf",))
    leaf_mats = [i for i, mat in enumerate(m.materials) if mat.is_leaf]
    on = np.concatenate([per[i].ravel() for i in leaf_mats])
    off = np.concatenate([per[i].ravel() for i in range(len(per)) if i not in leaf_mats])
    assert np.allclose(leaves[on, 1], plans[0].corners[0, 1], atol=1e-5) and np.ptp(leaves[off, 1]) > 0.5
    with pytest.raises(ValueError, match="onto_planes"):
        moved_geometry(m, plans, False, 1.0, onto_planes=("twig",))


def test_coverage_iou_is_the_metrics_iou():
    rng = np.random.default_rng(0)
    a = (rng.random((64, 64, 4)) * 255).astype(np.uint8)
    b = (rng.random((64, 64, 4)) * 255).astype(np.uint8)
    assert compare_coverage(a, b) == pytest.approx(compare(a, b)["iou"], abs=1e-12)


def test_a_default_cloud_records_which_plan_won(gl_ctx):
    m = generate("birch", seed=2, detail=0.5)
    cloud = build_cloud(m, ctx=gl_ctx, n_billboards=16, atlas_size=512)
    meta = cloud.meta
    assert set(meta["candidates"]) == {"planner"} | {f"slabs:{f}" for f in build_params()["slab_families"]}
    assert len(meta["candidates"]) >= 2
    won = meta["candidates"][meta["selected"]]
    assert won["iou"] == max(c["iou"] for c in meta["candidates"].values())
    # the slabs are a real candidate: on this birch they come within 0.1 of the planner's layers
    slabs = [c["iou"] for n, c in meta["candidates"].items() if n.startswith("slabs:")]
    assert min(slabs) > meta["candidates"]["planner"]["iou"] - 0.1
    assert cloud.n_billboards == won["quads"]
    # without slab families the planner's plan goes straight to the bake
    plans, info, _ = plan_cloud(m, build_params(n_billboards=16, slab_families=()), gl_ctx)
    assert "selected" not in info and "slabs" not in info
    # from 64 quads the planner offers the hierarchy's clusters beside the slabs; below, and
    # alone, its best labelling (here the one cluster)
    cands, _ = candidate_plans(m, build_params(n_billboards=64, atlas_size=512))
    assert cands[0][0] == "clusters" and cands[0][2]["n_clusters"] > 1
    cands, _ = candidate_plans(m, build_params(n_billboards=16))
    assert cands[0][0] == "planner" and cands[0][2]["n_clusters"] == 1
    assert candidate_plans(m, build_params(n_billboards=16, slab_families=()))[0][0][0] == "planner"
    with pytest.raises(ValueError, match="slab_families"):
        build_params(slab_families=("axes", "spheres"))
    with pytest.raises(ValueError, match="slab_families"):
        build_params(slab_families=3)
    assert build_params(slab_families="axes_diagonals,axes,axes_diagonals")["slab_families"] == ["axes_diagonals", "axes"]
    # other methods plan as they do: they are compared with the default one
    _, info, _ = plan_cloud(m, build_params(method="kmeans", n_billboards=16), gl_ctx)
    assert "selected" not in info


def test_the_served_chain_plans_without_slabs():
    from server.recipes import CHAIN_PARAMS

    assert len(CHAIN_PARAMS) >= 2 and all(p["slab_families"] == [] for p in CHAIN_PARAMS)


def test_views_follow_the_plants_size_and_see_what_the_metric_sees(gl_ctx):
    from server.metric import AlbedoMetric

    assert selection_views(111_712) == 6 and selection_views(8_604) == 16 and selection_views(58_008) == 12
    assert selection_views(10_000_000) == 6 and selection_views(0) == 16
    m = generate("hazel", seed=1, detail=0.5)
    views = CoverageViews(gl_ctx, m, n_views=5, size=64)
    assert views.reference.shape == (5, 64, 64)
    # one instanced draw into tiles covers the same pixels as the metric's draws one view at a time
    metric = AlbedoMetric(gl_ctx, m, n_views=5, size=16)
    for tile, ref in zip(views.reference, metric.reference):
        one = ref[..., 3][::-1] > 127
        assert one.sum() > 100 and (tile ^ one).mean() < 0.002
    assert views.iou(views.reference) == 1.0 and views.iou(np.zeros_like(views.reference)) == 0.0
    with pytest.raises(ValueError, match="index arrays"):
        views.render(np.zeros((3, 8)), [], m.materials)
    views.close()
    with pytest.raises(ValueError, match="n_views"):
        CoverageViews(gl_ctx, m, n_views=0)


def test_planning_reports_progress_per_candidate(gl_ctx):
    m = generate("hazel", seed=1, detail=0.3)
    calls = []
    build_cloud(m, ctx=gl_ctx, n_billboards=16, atlas_size=256, progress=lambda s, d, t: calls.append((s, d, t)))
    plan = [(d, t) for s, d, t in calls if s == "plan"]
    n = 1 + len(build_params()["slab_families"])  # the planner's and each slab family's
    assert plan[0] == (0, n + 1) and plan[-1] == (n + 1, n + 1)
    assert [d for d, _ in plan] == sorted(d for d, _ in plan) and len(plan) == n + 2
