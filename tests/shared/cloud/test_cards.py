"""Tight cards: convex polygons around each billboard's coverage, fewer fragments, same pixels."""
import numpy as np
import pytest

from shared.cloud.cards import card_polygon, cloud_cards


def inside(poly, pts):
    """(N,) whether points (N, 2) lie inside the convex CCW polygon (K, 2) (edges included)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    cross = (b[:, 0] - a[:, 0])[None] * (pts[:, 1, None] - a[None, :, 1]) - \
            (b[:, 1] - a[:, 1])[None] * (pts[:, 0, None] - a[None, :, 0])
    return np.all(cross >= -1e-9, axis=1)


@pytest.mark.parametrize("seed", range(6))
def test_polygon_is_convex_small_and_holds_every_covered_texel(seed):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(8, 60, 2)
    yy, xx = np.mgrid[0:h, 0:w]
    mask = np.zeros((h, w), bool)
    for _ in range(rng.integers(1, 4)):  # a few blobs, like a cluster's leaves
        cx, cy, r = rng.uniform(0, w), rng.uniform(0, h), rng.uniform(2, 0.4 * min(h, w))
        mask |= (xx - cx) ** 2 + (yy - cy) ** 2 < r * r
    poly = card_polygon(mask, pad=0.0)
    assert 3 <= len(poly) <= 8
    assert np.all(poly >= -1e-9) and np.all(poly <= 1 + 1e-9)
    # every covered texel's four corners are inside
    ys, xs = np.nonzero(mask)
    corners = np.concatenate([np.stack([xs + dx, ys + dy], 1) for dx in (0, 1) for dy in (0, 1)]) / [w, h]
    assert inside(poly, corners).all()
    d = np.diff(np.vstack([poly, poly[:1]]), axis=0)  # convex: every turn the same way
    assert np.all(d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1) >= -1e-9)


def test_a_diamond_gets_an_octagon_and_an_empty_mask_the_rectangle():
    yy, xx = np.mgrid[0:41, 0:41]
    diamond = np.abs(xx - 20) + np.abs(yy - 20) <= 18
    poly = card_polygon(diamond)
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    assert len(poly) > 4 and area < 0.7
    assert len(card_polygon(np.zeros((5, 5), bool))) == 4
    with pytest.raises(ValueError, match="mask"):
        card_polygon(np.zeros((0, 3), bool))


def test_cards_rasterise_fewer_fragments_and_draw_the_same_pixels(gl_ctx):
    from server.bake.cloud_baker import build_cloud
    from shared.gl.target import OffscreenTarget
    from shared.plant.generator import generate
    from shared.render.camera import Camera
    from shared.render.lighting import Light
    from shared.render.passes.billboards import BillboardPass
    from client.profiler import PassProfiler

    cloud = build_cloud(generate("hazel", seed=1, detail=0.3), ctx=gl_ctx, n_billboards=16, atlas_size=256)
    cards = cloud_cards(cloud)
    assert cards.area_ratio < 1.0 and len(np.unique(cards.card)) == cloud.n_billboards
    lo, hi = np.asarray(cloud.meta["bounds"])
    c = (lo + hi) / 2
    cam = Camera(position=c + [0.3, 0.2, 2.5 * np.linalg.norm(hi - lo)], target=c, fov=40.0)
    prof = PassProfiler(gl_ctx)
    images, frags = {}, {}
    target = OffscreenTarget(gl_ctx, (128, 128), samples=0)
    for tight in (False, True):
        bp = BillboardPass(gl_ctx, tight=tight)
        gpu = bp.upload(cloud)
        target.use(clear=(0, 0, 0, 1))
        prof.reset()
        with prof.section("cloud"):
            bp.draw(gpu, cam, Light(), 1.0)
        images[tight], frags[tight] = target.read()[..., :3], prof.passes["cloud"].fragments
        bp.release_all()
    target.release()
    prof.release()
    assert frags[True] <= frags[False]
    diff = np.abs(images[True].astype(int) - images[False].astype(int)).max(axis=2)
    assert (images[False].max(axis=2) > 0).sum() > 200  # the cloud is in view
    assert np.count_nonzero(diff > 8) <= 3  # the same picture, up to edge rounding
