import numpy as np
import pytest

from server.metric import AlbedoMetric, compare, metric_directions, shifted
from shared.plant.generator import generate


def test_directions_stay_above_the_lowest_elevation():
    d = metric_directions(32, -30.0)
    assert d.shape == (32, 3) and np.allclose(np.linalg.norm(d, axis=1), 1)
    assert d[:, 1].min() >= np.sin(np.radians(-30)) - 1e-9 and d[:, 1].max() > 0.9
    with pytest.raises(ValueError, match="n_views"):
        metric_directions(0)


def test_the_floor_is_a_quarter_pixel_shift():
    img = np.zeros((64, 64, 4), np.uint8)
    img[16:48, 16:48] = (40, 160, 40, 255)
    same = compare(img, img)
    assert same["iou"] == 1.0 and same["ssim"] == pytest.approx(1.0) and same["rmse"] == 0.0
    off = compare(img, shifted(img))
    # an 8x8-pixel square moved a quarter pixel: 7.75 of 8.25 columns overlap
    assert off["iou"] == pytest.approx(7.75 / 8.25, abs=1e-9)
    assert off["ssim"] < 1.0


def test_floor_of_a_plant_and_a_cloud_below_it(gl_ctx):
    from server.bake.cloud_baker import build_cloud

    m = generate("fern", seed=1, detail=0.5)
    metric = AlbedoMetric(gl_ctx, m, n_views=4, size=64)
    assert 0.6 < metric.floor["iou"] < 1.0
    q = metric.score(build_cloud(m, ctx=gl_ctx, n_billboards=8, atlas_size=256), per_view=True)
    assert len(q["views"]) == 4 and 0.2 < q["iou"] < metric.floor["iou"]
    assert q["worst_iou"] == min(v["iou"] for v in q["views"])


@pytest.mark.parametrize("plant,budget", [("fern", 32), ("hazel", 24)])
def test_refinement_brings_the_cloud_closer_to_its_plant(gl_ctx, plant, budget):
    """Refinement lowers the plane error by construction; the pictures must agree."""
    from server.bake.cloud_baker import build_cloud

    m = generate(plant, seed=0, detail=0.5)
    metric = AlbedoMetric(gl_ctx, m, n_views=8, size=96)
    # the planner alone: slab candidates would be judged beside either
    plain = build_cloud(m, ctx=gl_ctx, n_billboards=budget, atlas_size=512, refine=False, slab_families=())
    refined = build_cloud(m, ctx=gl_ctx, n_billboards=budget, atlas_size=512, slab_families=())
    assert refined.n_billboards <= budget
    assert refined.meta["plane_error"] < plain.meta["plane_error"]
    assert metric.score(refined)["iou"] > metric.score(plain)["iou"] + 0.02
