"""Horizon slices in two sets (x and z slabs), each shown by how squarely it faces the eye."""
import numpy as np
import pytest

from server.bake.cloud_baker import build_cloud
from server.bake.horizon import bake_horizon_tile
from shared.cloud.asset import BillboardCloud
from shared.gl.target import OffscreenTarget
from shared.plant.generator import generate
from shared.render.camera import Camera
from shared.render.lighting import Light
from shared.render.passes.billboards import BillboardPass
from shared.render.passes.far_tiles import FarTilePass
from shared.world.far_tile import merge_far_tile

SIZE = (192, 128)


@pytest.fixture(scope="module")
def slice_sets(gl_ctx):
    """The horizon slices of a 50 m tile of oaks, split into its x-normal and z-normal sets."""
    clouds = [build_cloud(generate("oak", detail=0.3), ctx=gl_ctx, n_billboards=6, atlas_size=256)]
    rng = np.random.default_rng(4)
    n = 90
    pos = np.column_stack([rng.uniform(0, 50, n), np.zeros(n), rng.uniform(0, 50, n)])
    tile = merge_far_tile(clouds, pos, rng.uniform(0, 2 * np.pi, n), rng.uniform(0.7, 1.2, n), np.zeros(n, int))
    fp = FarTilePass(gl_ctx, clouds)
    h = bake_horizon_tile(gl_ctx, fp, tile, level=0, k=3, texels=128)
    fp.release_all()

    def subset(sel):
        return BillboardCloud(h.corners[sel], h.normals[sel], h.clusters[sel], h.rects[sel], h.color, h.normal,
                              h.prelit, h.back, h.visibility, dict(h.meta))
    across_x = np.abs(h.normals[:, 0]) > 0.9
    assert across_x.sum() == 3 and (np.abs(h.normals[~across_x, 2]) > 0.9).sum() == 3
    return h, subset(across_x), subset(~across_x)


def coverage(ctx, cloud, cam, sets: bool, layers: bool = False, ramp=None) -> float:
    """Share of the picture the cloud covers, drawn by a pass with or without the set crossfade;
    ``layers``: the fragments that survive the alpha test instead, per pixel (no depth test)."""
    bp = BillboardPass(ctx, slice_sets=sets)
    q = ctx.query(samples=True)
    with OffscreenTarget(ctx, SIZE, samples=0) as t:
        t.use()
        ctx.depth_func = "1" if layers else "<"
        with q:
            bp.draw(bp.upload(cloud), cam, Light(), SIZE[0] / SIZE[1], slice_ramp=ramp)
        ctx.depth_func = "<"
        img = t.read()
    bp.release_all()
    return q.samples / (SIZE[0] * SIZE[1]) if layers else float((img[..., 3] > 127).mean())


def test_a_set_seen_edge_on_fades_out_and_the_facing_one_stays(gl_ctx, slice_sets):
    whole, across_x, across_z = slice_sets
    along_z = Camera(position=(25, 20, -60), target=(25, 8, 25), fov=50, near=5, far=1000)
    # without the crossfade the edge-on slabs (normals along x) show as streaks
    streaks = coverage(gl_ctx, across_x, along_z, sets=False)
    facing = coverage(gl_ctx, across_z, along_z, sets=False)
    print(f"edge-on set {streaks:.3f}, facing set {facing:.3f}")
    assert streaks > 0.02 and facing > 0.1
    assert coverage(gl_ctx, across_x, along_z, sets=True) < 0.25 * streaks
    assert coverage(gl_ctx, across_z, along_z, sets=True) > 0.95 * facing
    # both sets together cover what the facing one does, not their union
    both = coverage(gl_ctx, whole, along_z, sets=True)
    assert abs(both - facing) < 0.05 * facing
    assert coverage(gl_ctx, whole, along_z, sets=False) > both


def test_at_45_degrees_each_set_shows_about_half(gl_ctx, slice_sets):
    _, across_x, across_z = slice_sets
    diagonal = Camera(position=(-50, 20, -50), target=(25, 8, 25), fov=50, near=5, far=1000)
    for part in (across_x, across_z):
        alone = coverage(gl_ctx, part, diagonal, sets=False, layers=True)
        faded = coverage(gl_ctx, part, diagonal, sets=True, layers=True)
        print(f"45 degrees: alone {alone:.3f}, crossfaded {faded:.3f}")
        assert alone > 0.05
        assert 0.35 * alone < faded < 0.65 * alone


def test_the_distance_ramp_hides_slices_nearer_than_its_start(gl_ctx, slice_sets):
    """Where the tile's plants are drawn too, a slice fragment shows by its distance from the eye."""
    whole, _, _ = slice_sets
    eye = np.array([25.0, 20.0, -60.0])
    view = Camera(position=tuple(eye), target=(25, 8, 25), fov=50, near=5, far=1000)
    full = coverage(gl_ctx, whole, view, sets=True, layers=True)
    corners = whole.corners.reshape(-1, 3)
    near, far = np.linalg.norm(corners - eye, axis=1).min(), np.linalg.norm(corners - eye, axis=1).max()
    assert full > 0.05
    assert coverage(gl_ctx, whole, view, sets=True, layers=True, ramp=(0.0, 1.0)) == pytest.approx(full)
    assert coverage(gl_ctx, whole, view, sets=True, layers=True, ramp=(far + 1.0, 1.0)) == 0.0
    mid = coverage(gl_ctx, whole, view, sets=True, layers=True, ramp=((near + far) / 2, 1.0))
    assert 0.05 * full < mid < 0.9 * full
    # a ramp's middle shows about half of what lies there: a wide ramp over the whole tile keeps less
    # than all and more than a quarter
    wide = coverage(gl_ctx, whole, view, sets=True, layers=True, ramp=(near - 1.0, far - near + 2.0))
    assert 0.25 * full < wide < 0.75 * full


def test_a_ramp_for_a_pass_without_slice_sets_is_refused(gl_ctx, slice_sets):
    whole, _, _ = slice_sets
    bp = BillboardPass(gl_ctx)
    try:
        with pytest.raises(ValueError, match="slice_sets"):
            bp.draw(bp.upload(whole), Camera(position=(25, 20, -60), target=(25, 8, 25)), Light(), 1.5,
                    slice_ramp=(50.0, 10.0))
    finally:
        bp.release_all()
