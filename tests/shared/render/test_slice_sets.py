"""Horizon slices in two sets (x and z slabs), each shown by how squarely it faces the eye."""
import numpy as np
import pytest

from shared.cloud.asset import BillboardCloud
from shared.gl.target import OffscreenTarget
from shared.render.camera import Camera
from shared.render.lighting import Light
from client.profiler import PassProfiler
from shared.render.passes.billboards import BillboardPass, slice_cut_ratio
from shared.render.slice_cut import SliceCut

SIZE = (192, 128)


@pytest.fixture(scope="module")
def slice_sets(bake_oak_horizon):
    """The horizon slices of a 50 m tile of oaks, split into its x-normal and z-normal sets."""
    h = bake_oak_horizon(n=90, seed=4, detail=0.3, atlas=256, texels=128)

    def subset(sel):
        return BillboardCloud(h.corners[sel], h.normals[sel], h.clusters[sel], h.rects[sel], h.color, h.normal,
                              h.prelit, h.back, h.visibility, dict(h.meta))
    across_x = np.abs(h.normals[:, 0]) > 0.9
    assert across_x.sum() == 3 and (np.abs(h.normals[~across_x, 2]) > 0.9).sum() == 3
    return h, subset(across_x), subset(~across_x)


def coverage(ctx, cloud, cam, sets: bool, layers: bool = False, ramp=None, cut=None) -> float:
    """Share of the picture the cloud covers, drawn by a pass with or without the set crossfade;
    ``layers``: the fragments that survive the alpha test instead, per pixel (no depth test).
    ``ramp`` (start, width): a slice cut by distance from the eye; ``cut`` any SliceCut."""
    if ramp is not None:
        cut = SliceCut.by_distance(cam.position, *ramp)
    bp = BillboardPass(ctx, slice_sets=sets)
    q = ctx.query(samples=True)
    with OffscreenTarget(ctx, SIZE, samples=0) as t:
        t.use()
        ctx.depth_func = "1" if layers else "<"
        with q:
            bp.draw(bp.upload(cloud), cam, Light(), SIZE[0] / SIZE[1], slice_cut=cut)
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


def rasterised(ctx, cloud, cam, sets: bool) -> int:
    """Fragment-shader invocations of drawing ``cloud`` (every fragment rasterised, kept or not)."""
    bp = BillboardPass(ctx, slice_sets=sets)
    prof = PassProfiler(ctx)
    if prof._lib is None:
        pytest.skip("no GL library with pipeline statistics queries")
    try:
        gpu = bp.upload(cloud)   # outside the count: llvmpipe makes mip levels with fragments
        with OffscreenTarget(ctx, SIZE, samples=0) as t:
            t.use()
            with prof.section("slices"):
                bp.draw(gpu, cam, Light(), SIZE[0] / SIZE[1])
    finally:
        prof.release()
        bp.release_all()
    return prof.passes["slices"].fragments


def test_a_set_whose_share_is_nil_is_cut_before_it_is_rasterised(gl_ctx, slice_sets):
    """Seen along z the x slabs keep no texel (SLICE_CUT_SHARE): their fragments are never made,
    while the z slabs, and both sets seen from 45 degrees (within 6 over the whole tile), are
    rasterised whole."""
    _, across_x, across_z = slice_sets
    along_z = Camera(position=(25, 20, -60), target=(25, 8, 25), fov=50, near=5, far=1000)
    diagonal = Camera(position=(-200, 40, -200), target=(25, 8, 25), fov=16, near=5, far=1000)
    edge_on, plain_edge_on = rasterised(gl_ctx, across_x, along_z, True), rasterised(gl_ctx, across_x, along_z, False)
    facing, plain_facing = rasterised(gl_ctx, across_z, along_z, True), rasterised(gl_ctx, across_z, along_z, False)
    print(f"along z: edge-on set {edge_on} of {plain_edge_on} fragments, facing set {facing} of {plain_facing}")
    assert plain_edge_on > 500 and plain_facing > 500
    assert edge_on < 0.02 * plain_edge_on
    assert facing > 0.98 * plain_facing
    for part in (across_x, across_z):
        cut, plain = rasterised(gl_ctx, part, diagonal, True), rasterised(gl_ctx, part, diagonal, False)
        assert cut > 0.98 * plain > 500


def test_the_cut_ratio_is_where_a_set_keeps_the_cut_share():
    for power in (4, 8, 16):
        r = slice_cut_ratio(power, 1 / 256)
        assert r ** power / (r ** power + 1) == pytest.approx(1 / 256)
    with pytest.raises(ValueError, match="0.7"):
        slice_cut_ratio(4, 0.7)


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


def test_a_cut_in_time_shows_by_its_old_sphere_then_its_new_one(gl_ctx, slice_sets):
    """The cut in time: a step at the radius about the old centre and the new one, mixed by t. With
    the new centre 10 m nearer the tile, the slices between the spheres show at t = 0 and not at 1
    (they are plants then), about half of them half way."""
    whole, _, _ = slice_sets
    eye = np.array([25.0, 20.0, -60.0])
    view = Camera(position=tuple(eye), target=(25, 8, 25), fov=50, near=5, far=1000)
    full = coverage(gl_ctx, whole, view, sets=True, layers=True)
    d = np.linalg.norm(whole.corners.reshape(-1, 3) - eye, axis=1)
    radius = (d.min() + d.max()) / 2
    ahead = eye + 10.0 * np.array([0.0, -12.0, 85.0]) / np.linalg.norm([0.0, -12.0, 85.0])   # toward the tile

    def shown(t):
        return coverage(gl_ctx, whole, view, sets=True, layers=True, cut=SliceCut(radius, 0.0, eye, ahead, t))
    old, mid, new = shown(0.0), shown(0.5), shown(1.0)
    print(f"whole {full:.3f}: t = 0 {old:.3f}, 0.5 {mid:.3f}, 1 {new:.3f}")
    assert old == pytest.approx(coverage(gl_ctx, whole, view, sets=True, layers=True, ramp=(radius, 0.0)))
    assert 0.05 * full < new < old < 0.95 * full   # the new sphere reaches further into the tile
    assert new + 0.3 * (old - new) < mid < new + 0.7 * (old - new)


def test_a_ramp_for_a_pass_without_slice_sets_is_refused(gl_ctx, slice_sets):
    whole, _, _ = slice_sets
    bp = BillboardPass(gl_ctx)
    try:
        with pytest.raises(ValueError, match="slice_sets"):
            bp.draw(bp.upload(whole), Camera(position=(25, 20, -60), target=(25, 8, 25)), Light(), 1.5,
                    slice_cut=SliceCut.by_distance((25, 20, -60), 50.0, 10.0))
    finally:
        bp.release_all()


def picture(ctx, bp, gpu, cam, light) -> np.ndarray:
    """(H, W, 4) float of ``gpu`` drawn by ``bp`` over black, with fog."""
    with OffscreenTarget(ctx, SIZE, samples=0) as t:
        t.use(clear=(0, 0, 0, 0))
        bp.draw(gpu, cam, light, SIZE[0] / SIZE[1], fog=((0.7, 0.8, 0.9), 0.0012))
        return t.read().astype(np.float32)


def block_means(img, covered, k=4):
    """(H/k, W/k, 3) mean colour of the covered pixels of each k x k block, and where half are covered."""
    h, w = (n // k for n in covered.shape)
    c = covered[:h * k, :w * k].reshape(h, k, w, k).sum((1, 3))
    s = (img[:h * k, :w * k, :3] * covered[:h * k, :w * k, None]).reshape(h, k, w, k, 3).sum((1, 3))
    return s / np.maximum(c, 1)[..., None], c >= k * k // 2


RELIGHT_VIEWS = {
    "front of the z set": Camera(position=(25, 20, -60), target=(25, 8, 25), fov=50, near=5, far=1000),
    "diagonal": Camera(position=(-50, 20, -50), target=(25, 8, 25), fov=50, near=5, far=1000),
    "from behind, toward the sun": Camera(position=(60, 15, 110), target=(25, 8, 25), fov=50, near=5, far=1000),
}


def test_relit_slices_match_the_slices_lit_per_fragment(gl_ctx, slice_sets):
    """The lighting atlas gives the picture the per-fragment lighting gives, from either side of the
    slices and toward the sun (the light through the leaves), and the draw does read it."""
    whole, _, _ = slice_sets
    light = Light(sun_dir=(-0.3, 0.6, -0.74))
    plain = BillboardPass(gl_ctx, slice_sets=True)
    try:
        gp = plain.upload(whole)
        before = {k: picture(gl_ctx, plain, gp, cam, light) for k, cam in RELIGHT_VIEWS.items()}
    finally:
        plain.release_all()
    bp = BillboardPass(gl_ctx, slice_sets=True, relight=True)
    try:
        gpu = bp.upload(whole)  # relit as it is uploaded, for the default sun
        assert bp.is_relit(gpu, Light()) and not bp.is_relit(gpu, light)
        assert bp.relight(gpu, light) and bp.is_relit(gpu, light)
        for name, cam in RELIGHT_VIEWS.items():
            after = picture(gl_ctx, bp, gpu, cam, light)
            covered = before[name][..., 3] > 127
            assert covered.mean() > 0.05
            # the same fragments survive, as bright, and alike over 4 x 4 pixels. Per pixel they differ:
            # lighting filtered across texels is smoother than the lighting of filtered normals
            assert np.array_equal(covered, after[..., 3] > 127)
            bias = (after[..., :3] - before[name][..., :3])[covered].mean(0)
            a, m = block_means(after, covered)
            b, _ = block_means(before[name], covered)
            contrast = after[..., :3][covered].std() / before[name][..., :3][covered].std()
            print(f"{name}: mean difference {bias} levels, over 4 x 4 blocks {np.abs(a - b)[m].mean():.2f}, "
                  f"contrast {contrast:.2f}")
            assert np.all(np.abs(bias) < 3.0) and np.abs(a - b)[m].mean() < 5.0 and contrast > 0.7
        # a lighting atlas of zeros (no sky, every side facing away from a sun behind bark) turns them black
        # (only the fog's air is left of them)
        gpu.lit.write(np.zeros((*gpu.lit.size, 4), np.uint8).tobytes())
        gpu.lit.build_mipmaps()
        dark = picture(gl_ctx, bp, gpu, RELIGHT_VIEWS["diagonal"], light)
        covered = dark[..., 3] > 127
        assert dark[..., :3][covered].mean() < 0.5 * before["diagonal"][..., :3][covered].mean()
    finally:
        bp.release_all()


def test_the_lighting_atlas_follows_the_snapped_sun(gl_ctx, slice_sets):
    whole, _, _ = slice_sets
    bp = BillboardPass(gl_ctx, slice_sets=True, relight=True)
    try:
        gpu = bp.upload(whole)
        sun = np.array([-0.3, 0.6, -0.74])
        light = Light(sun_dir=tuple(sun / np.linalg.norm(sun)))
        assert not bp.is_relit(gpu, light)
        assert bp.relight(gpu, light)
        assert not bp.relight(gpu, light)  # the same sun: nothing to do
        # the per-fragment lighting's normal and visibility atlases never stay on the GPU
        assert gpu.textures[1].size == (1, 1) and gpu.textures[4].size == (1, 1)
        # and a cloud uploaded after a draw is relit for that draw's sun
        picture(gl_ctx, bp, gpu, RELIGHT_VIEWS["diagonal"], light)
        assert bp.is_relit(bp.upload(whole), light)
        # within the shadow map's sun step, the same atlas
        nudged = Light(sun_dir=tuple(np.array(light.sun_dir) + np.array([0.001, 0.0, 0.0])))
        assert bp.is_relit(gpu, nudged) and not bp.relight(gpu, nudged)
        # a sun 10 degrees round: stale, drawn from the old atlas until relit; then as a cloud
        # relit for that sun straight away
        c, s = np.cos(np.radians(10)), np.sin(np.radians(10))
        x, y, z = light.sun_dir
        turned = Light(sun_dir=(c * x - s * z, y, s * x + c * z))
        assert not bp.is_relit(gpu, turned)
        cam = RELIGHT_VIEWS["diagonal"]
        fresh = BillboardPass(gl_ctx, slice_sets=True, relight=True)
        try:
            g2 = fresh.upload(whole)
            assert fresh.relight(g2, turned)
            expected = picture(gl_ctx, fresh, g2, cam, turned)
        finally:
            fresh.release_all()
        stale = picture(gl_ctx, bp, gpu, cam, turned)
        assert not np.array_equal(stale, expected)
        assert bp.relight(gpu, turned) and bp.relit_count == 4  # upload, light, the second upload, turned
        assert np.array_equal(picture(gl_ctx, bp, gpu, cam, turned), expected)
        # drawn rotated, the atlas would light it in the wrong frame
        with pytest.raises(ValueError, match="without rotation"):
            bp.draw(gpu, cam, turned, 1.5, model_matrix=np.array([[0, 0, 1, 0], [0, 1, 0, 0], [-1, 0, 0, 0],
                                                                   [0, 0, 0, 1]], float))
    finally:
        bp.release_all()
    assert gpu.lit is None and gpu.relight_vao is None and gpu.source is None


def test_relight_is_refused_where_it_cannot_hold(gl_ctx, slice_sets):
    whole, _, _ = slice_sets
    with pytest.raises(ValueError, match="instanced"):
        BillboardPass(gl_ctx, instanced=True, relight=True)
    bp = BillboardPass(gl_ctx, slice_sets=True)
    try:
        with pytest.raises(ValueError, match="relight=True"):
            bp.relight(bp.upload(whole), Light())
    finally:
        bp.release_all()


def test_slabs_are_drawn_nearest_first_from_each_side():
    """Three slabs across x and three across z: for an eye on each side of the centre, the x slabs
    come in order of x toward the eye, the z slabs of z, whatever order the cloud lists them in."""
    from shared.render.passes.billboards import SLAB_SIDES, slab_orders
    quads, normals = [], []
    for k, x in enumerate((40.0, 10.0, 25.0)):      # x slabs, listed out of order
        quads.append([[x, 0, 0], [x, 0, 50], [x, 20, 50], [x, 20, 0]])
        normals.append([1.0, 0.0, 0.0])
    for z in (25.0, 40.0, 10.0):                    # z slabs
        quads.append([[0, 0, z], [50, 0, z], [50, 20, z], [0, 20, z]])
        normals.append([0.0, 0.0, -1.0])
    corners, normals = np.array(quads), np.array(normals)
    tris = (np.array([[0, 1, 2], [0, 2, 3]])[None] + 4 * np.arange(6)[:, None, None]).reshape(-1, 3)
    card = np.repeat(np.arange(6), 4)
    orders = slab_orders(corners, normals, tris, card)
    assert orders.shape == (4, 12, 3)
    for (sx, sz), order in zip(SLAB_SIDES, orders):
        cards = card[order[::2, 0]]                   # each billboard's first triangle, in draw order
        xs = [corners[c, 0, 0] for c in cards if c < 3]
        zs = [corners[c, 0, 2] for c in cards if c >= 3]
        assert xs == sorted(xs, reverse=sx > 0) and zs == sorted(zs, reverse=sz > 0)
        assert sorted(map(tuple, order)) == sorted(map(tuple, tris))   # every triangle once
    with pytest.raises(ValueError, match="normals"):
        slab_orders(corners, normals[:5], tris, card)
    # the order a draw takes for an eye: the one that puts the slab nearest that eye first
    from shared.render.passes.billboards import slab_side
    for eye in ([80.0, 5, 80.0], [-30.0, 5, 80.0], [80.0, 5, -30.0], [-30.0, 5, -30.0]):
        first = card[orders[slab_side(np.array(eye), corners)][::2, 0]]
        nearest_x = min(range(3), key=lambda c: abs(corners[c, 0, 0] - eye[0]))
        nearest_z = 3 + min(range(3), key=lambda c: abs(corners[3 + c, 0, 2] - eye[2]))
        assert [c for c in first if c < 3][0] == nearest_x and [c for c in first if c >= 3][0] == nearest_z
