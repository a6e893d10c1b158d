"""The transition band, pixel by pixel: geometry thins out while the billboards grow in."""
import numpy as np
import pytest

from server.bake.cloud_baker import build_cloud
from shared.cloud.params import CHAIN_OVERRIDES
from shared.render.camera import Camera
from shared.render.crossfade import THRESHOLDS, alpha_threshold, band_state, fade_ranks, keep_fraction
from shared.plant.generator import generate
from shared.render.lighting import Light
from shared.gl.target import OffscreenTarget
from client.renderer import ForestRenderer, RenderOptions
from client.scene import Frame


def test_band_states_and_order():
    assert list(band_state(np.array([0.0, 10.0, 10.5, 12.0, 14.0, 20.0]), 10.0, 5.0)) == [0, 0, 1, 2, 4, 5]
    assert list(alpha_threshold(np.arange(6))) == list(THRESHOLDS) == [1.0, 0.9, 0.8, 0.7, 0.6, 0.5]
    assert list(keep_fraction(np.arange(6))) == pytest.approx([1.0, 0.8, 0.6, 0.4, 0.2, 0.0])
    m = generate("hazel", detail=0.5)
    r = fade_ranks(m)
    leaf_vertices = np.unique(m.triangles[m.leaf_mask])
    bark_vertices = np.unique(m.triangles[~m.leaf_mask])
    assert np.all(r[bark_vertices] == 0) and np.all(r[leaf_vertices] > 0)
    assert np.array_equal(r, fade_ranks(m)), "the order must be stable"


@pytest.fixture(scope="module")
def renderer(gl_ctx):
    m = generate("hazel", detail=0.5)
    cloud = build_cloud(m, ctx=gl_ctx, n_billboards=24, atlas_size=512, **CHAIN_OVERRIDES)  # as the server's chain
    r = ForestRenderer(gl_ctx)
    r.set_species([m], [[cloud]], [cloud])
    yield r
    r.close()


def draw(gl_ctx, renderer, geometry=None, billboards=None):
    cam = Camera(position=(0, 1.5, 8), target=(0, 1.5, 0), fov=35, near=0.1, far=100)
    opt = RenderOptions(terrain=False, far=False, horizon=False, fog_density=0.0)
    with OffscreenTarget(gl_ctx, (160, 160)) as t:
        t.use(clear=(0, 0, 0, 0))
        st = renderer.draw(Frame([geometry], [[billboards]]), cam, Light(), 1.0, opt)
        img = t.read()
    # the sky fills the background: a plant pixel is one that differs from an empty frame
    return img, st


def test_crossfade_steps_read_back(gl_ctx, renderer):
    empty, _ = draw(gl_ctx, renderer)
    geo_cov, bb_cov = [], []
    for state in range(6):
        row = np.array([[0, 0, 0, 1.0, 1.0, 0.0, 0.0]], np.float32)
        g = row.copy(); g[0, 6] = keep_fraction(state)
        b = row.copy(); b[0, 6] = alpha_threshold(state)
        gi, _ = draw(gl_ctx, renderer, geometry=g if state < 5 else None)
        bi, _ = draw(gl_ctx, renderer, billboards=b if state > 0 else None)
        geo_cov.append((np.abs(gi.astype(int) - empty).sum(2) > 30).mean())
        bb_cov.append((np.abs(bi.astype(int) - empty).sum(2) > 30).mean())
    print("geometry coverage by state", np.round(geo_cov, 4), "billboards", np.round(bb_cov, 4))
    assert bb_cov[0] == 0.0 and geo_cov[5] == 0.0, "band start: geometry only; end: billboards only"
    assert geo_cov[0] > 0.05 and bb_cov[5] > 0.05
    assert all(a > b for a, b in zip(geo_cov[:5], geo_cov[1:5])), "geometry must thin out step by step"
    assert all(a < b for a, b in zip(bb_cov[1:], bb_cov[2:])), "billboards must grow in step by step"


def ellipsoid():
    """Smooth normals with a clear left and right, unlike foliage."""
    import trimesh
    from shared.plant.model import BARK, Material, PlantModel
    s = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    s.apply_scale([1.0, 0.85, 0.7])
    s.apply_translation([0, 1.5, 0])
    tex = np.full((8, 8, 4), 255, np.uint8)
    tex[..., :3] = (150, 110, 70)
    n = len(s.faces)
    return PlantModel(positions=s.vertices, normals=s.vertex_normals, uvs=np.zeros((len(s.vertices), 2)),
                      triangles=s.faces, material=np.zeros(n), branch=np.zeros(n), parent=[-1], level=[0],
                      base=[[0, 0, 0]], axis=[[0, 1, 0]], materials=(Material("bark", BARK, tex),))


def test_instanced_billboards_follow_the_light_prelit_do_not(gl_ctx):
    m = ellipsoid()
    cloud = build_cloud(m, ctx=gl_ctx, method="kmeans", n_billboards=3, atlas_size=256, flat_threshold=0.0)
    renderer = ForestRenderer(gl_ctx)
    renderer.set_species([m], [[cloud]], [cloud])
    row = np.array([[0, 0, 0, 1.0, 1.0, 0.0, 0.5]], np.float32)
    cam = Camera(position=(0, 1.5, 8), target=(0, 1.5, 0), fov=35, near=0.1, far=100)
    empty, _ = draw(gl_ctx, renderer)

    def asymmetry(mode, sun):
        """Mean brightness of the plant's left half minus its right half."""
        opt = RenderOptions(terrain=False, far=False, horizon=False, fog_density=0.0, lighting=mode)
        with OffscreenTarget(gl_ctx, (160, 160)) as t:
            t.use(clear=(0, 0, 0, 0))
            renderer.draw(Frame([None], [[row]]), cam, Light(sun_dir=sun), 1.0, opt)
            img = t.read().astype(float)
        plant = np.abs(img - empty).sum(2) > 30
        g = img[..., :3].mean(2)
        return g[:, :80][plant[:, :80]].mean() - g[:, 80:][plant[:, 80:]].mean()

    left, right = (-1.0, 0.4, 0.3), (1.0, 0.4, 0.3)
    a, b = asymmetry("normal", left), asymmetry("normal", right)
    assert a > b + 5, f"normal-mapped billboards must brighten toward the sun: {a:.1f} vs {b:.1f}"
    pa, pb = asymmetry("prelit", left), asymmetry("prelit", right)
    renderer.close()
    assert abs(pa - pb) < 0.5, "pre-lit billboards must not follow the light"


def test_tiles_in_the_slice_band_crossfade_far_tile_against_slices():
    """A tile the server streams as far tile and as slices is drawn as both, thresholds complementary."""
    from client.scene import Scene, Tile
    from shared.wire.messages import TileRef
    from shared.world.spec import load_world
    from shared.world.tiles import LodConfig

    world = load_world("mixed-300")
    lod = LodConfig()
    focal = 665.0
    b = lod.far_boundary(focal, world.tile_size)
    scene = Scene(world, lod)
    box = np.array([[0.0, 0.0, 200.0], [50.0, 20.0, 250.0]])
    band, plain = (0, 0, 4), (0, 1, 4)
    for key in (band, plain):
        for kind in ("far", "horizon") if key == band else ("far",):
            ref = TileRef(*key, kind)
            scene.tiles[ref] = Tile(ref, 2, None, 0, box)
    d_band = b + 0.25 * lod.slice_fade * b  # three quarters of the way into the band
    scene.set_tileset([[*band, "far", 2, d_band], [*band, "horizon", 3, d_band], [*plain, "far", 2, b]])
    view = Camera(position=(25.0, 10.0, 0.0), target=(25.0, 10.0, 225.0), fov=60.0, far=3000.0)
    frame = scene.frame(view.position, view.projection(1.0) @ view.view(), focal)
    far, horizon = dict(frame.far), dict(frame.horizon)
    t = lod.slice_fade_t(d_band, focal, world.tile_size)
    assert float(t) == pytest.approx(0.75)
    assert far[TileRef(*band, "far")] == pytest.approx(0.5 + 0.5 * t)
    assert horizon[TileRef(*band, "horizon")] == pytest.approx(1.0 - 0.5 * t)
    assert far[TileRef(*plain, "far")] == 0.5  # a tile streamed once is drawn whole


def test_cloud_level_follows_projected_size_and_crossfades_between_levels():
    from shared.render.crossfade import cloud_levels
    switch, fade = (200.0, 80.0, 30.0), 0.2
    h = np.array([1000.0, 240.1, 200.0, 100.0, 80.0, 40.0, 25.0, 5.0])
    level, f = cloud_levels(h, switch, fade)
    assert list(level) == [0, 0, 0, 1, 1, 2, 3, 3]
    assert f[0] == 0 and f[1] == 0 and f[2] == pytest.approx(0.5) and f[4] == pytest.approx(0.5)
    # moving a plant away makes its mix change continuously: the finer level's threshold only rises
    hs = np.geomspace(400, 10, 400)
    lv, fr = cloud_levels(hs, switch, fade)
    c = lv + fr
    assert np.all(np.diff(c) >= -1e-9) and np.max(np.diff(c)) < 0.05, "level coordinate must be continuous"
    with pytest.raises(ValueError, match="decreasing"):
        cloud_levels(h, (30.0, 80.0), fade)


def test_scene_puts_each_plant_in_its_chain_level_with_complementary_thresholds():
    from client.scene import Scene, Tile
    from shared.plant.species import get_species
    from shared.wire.messages import TileRef
    from shared.world.spec import load_world
    from shared.world.tiles import LodConfig

    world = load_world("forest-1000")
    lod = LodConfig(cloud_fade_s=0.0)   # the crossfade by size
    scene = Scene(world, lod, levels=4)
    s = 0
    h = get_species(world.species[s].species).height
    focal = 600.0
    # plants straight ahead at distances giving chosen projected heights
    px = np.array([800.0, 400.0, 300.0, 100.0, 60.0, 20.0])
    d = h * focal / px
    pos = np.column_stack([np.zeros(len(d)), np.zeros(len(d)), d - 1.0]).astype(np.float32)  # eye at z = -1
    payload = {"pos": pos, "scale": np.ones(len(d), np.float32), "cos": np.ones(len(d), np.float32),
               "sin": np.zeros(len(d), np.float32), "species": np.full(len(d), s)}
    ref = TileRef(0, 0, 0, "instances")
    scene.tiles[ref] = Tile(ref, 1, payload, 0, np.array([[-5.0, -5.0, 0.0], [5.0, 50.0, d.max() + 5]]))
    scene.set_tileset([[0, 0, 0, "instances", 1, 0.0]])
    view = Camera(position=(0.0, 0.0, -1.0), target=(0.0, 0.0, 10.0), fov=60.0, far=5000.0)
    frame = scene.frame(view.position, view.projection(1.0) @ view.view(), focal)
    rows = frame.billboards[s]
    where = {}
    for lv, r in enumerate(rows):
        for z, thr in zip([] if r is None else r[:, 2], [] if r is None else r[:, 6]):
            where.setdefault(round(float(z), 3), []).append((lv, float(thr)))
    by_px = {p: where[round(float(z), 3)] for p, z in zip(px, pos[:, 2])}
    assert [lv for lv, _ in by_px[800.0]] == [0] and [lv for lv, _ in by_px[300.0]] == [1]
    assert [lv for lv, _ in by_px[100.0]] == [2] and [lv for lv, _ in by_px[20.0]] == [3]
    for p in (400.0, 60.0):  # on a switch: both levels, thresholds summing to 1.5 (half each)
        (la, ta), (lb, tb) = sorted(by_px[p])
        assert lb == la + 1 and ta + tb == pytest.approx(1.5) and ta == pytest.approx(0.75, abs=0.03)


def one_species_row(scene, world, s, d):
    """A tile of species ``s`` plants straight ahead of an eye at z = -1, at distances ``d``."""
    from client.scene import Tile
    from shared.wire.messages import TileRef
    pos = np.column_stack([np.zeros(len(d)), np.zeros(len(d)), np.asarray(d) - 1.0]).astype(np.float32)
    payload = {"pos": pos, "scale": np.ones(len(d), np.float32), "cos": np.ones(len(d), np.float32),
               "sin": np.zeros(len(d), np.float32), "species": np.full(len(d), s)}
    ref = TileRef(0, 0, 0, "instances")
    scene.tiles[ref] = Tile(ref, 1, payload, 0, np.array([[-5.0, -5.0, 0.0], [5.0, 50.0, max(d) + 5]]))
    scene.set_tileset([[0, 0, 0, "instances", 1, 0.0]])
    return payload


def drawn_levels(scene, eye_z, focal, now, s=0):
    """{plant index: [(level, threshold)]} of one frame, the eye at (0, 0, eye_z) looking down +z."""
    view = Camera(position=(0.0, 0.0, eye_z), target=(0.0, 0.0, eye_z + 10.0), fov=60.0, far=5000.0)
    frame = scene.frame(view.position, view.projection(1.0) @ view.view(), focal, now=now)
    out = {}
    for lv, r in enumerate(frame.billboards[s]):
        for z, thr in zip([] if r is None else r[:, 2], [] if r is None else r[:, 6]):
            out.setdefault(round(float(z), 2), []).append((lv, round(float(thr), 4)))
    return out


def test_chain_levels_crossfade_in_time_with_hysteresis_and_a_still_camera_draws_each_plant_once():
    """With cloud_fade_s a plant on a switch is drawn once; moved across it, it fades to the next
    level over cloud_fade_s with complementary thresholds; back and forth within the hysteresis
    it keeps its level; turned back mid-fade it continues from where it was."""
    from client.scene import Scene
    from shared.plant.species import get_species
    from shared.world.spec import load_world
    from shared.world.tiles import LodConfig

    world = load_world("forest-1000")
    lod = LodConfig(cloud_fade_s=0.5)
    scene = Scene(world, lod, levels=4)
    h, focal = get_species(world.species[0].species).height, 600.0
    d = h * focal / np.array([400.0, 60.0])   # on two switches
    payload = one_species_row(scene, world, 0, d)
    z = [round(float(v), 2) for v in payload["pos"][:, 2]]
    first = drawn_levels(scene, -1.0, focal, now=10.0)
    assert [len(first[k]) for k in z] == [1, 1], first   # no fade when a plant is first seen
    assert all(t == 0.5 for k in z for _, t in first[k])
    # the eye steps back 5 %: the 400 px plant is 381 px, within the hysteresis (400 / 1.12 = 357)
    still = drawn_levels(scene, -1.0 - 0.05 * d[0], focal, now=10.1)
    assert [lv for lv, _ in still[z[0]]] == [first[z[0]][0][0]]
    # 20 % back: it leaves its level's range and fades to the next over 0.5 s
    back = -1.0 - 0.2 * d[0]
    start = drawn_levels(scene, back, focal, now=11.0)[z[0]]
    assert len(start) == 1 and start[0][1] == 0.5   # the change begins: the old level still whole
    mid = sorted(drawn_levels(scene, back, focal, now=11.25)[z[0]])
    (la, ta), (lb, tb) = mid
    assert lb == la + 1 and ta == pytest.approx(0.75, abs=1e-3) and tb == pytest.approx(0.75, abs=1e-3)
    done = drawn_levels(scene, back, focal, now=11.6)[z[0]]
    assert done == [(lb, 0.5)]
    # turned back mid-fade: the mix continues from where it was, no jump
    drawn_levels(scene, -1.0 + 0.2 * d[0], focal, now=12.0)          # starts back toward the finer level
    q = sorted(drawn_levels(scene, -1.0 + 0.2 * d[0], focal, now=12.1)[z[0]])
    assert q[0][0] == la and q[0][1] == pytest.approx(0.5 + 0.5 * 0.8, abs=1e-3)
    drawn_levels(scene, back, focal, now=12.1)                         # and away again at once
    r = sorted(drawn_levels(scene, back, focal, now=12.1)[z[0]])
    assert r[0][1] == pytest.approx(q[0][1], abs=1e-3) and r[1][1] == pytest.approx(q[1][1], abs=1e-3)


def test_timed_levels_jump_at_once_across_more_than_one_level():
    from shared.render.crossfade import timed_cloud_levels
    switch = (400.0, 200.0, 60.0)
    state = (np.array([0]), np.array([0]), np.array([-np.inf]))
    lo, f, new = timed_cloud_levels(np.array([30.0]), switch, 0.12, 0.4, 5.0, *state)
    assert lo[0] == 3 and f[0] == 0.0 and new[0][0] == 3
    with pytest.raises(ValueError, match="duration"):
        timed_cloud_levels(np.array([30.0]), switch, 0.12, 0.0, 5.0, *state)


def _sliced_tile_scene(lod, d):
    """A scene with one tile of spruce at half size (96 to 144 px tall here, inside one chain level:
    no level crossfade) at distances ``d`` along z from an eye at z = -1, streamed as plants and
    slices; and the view and a reader of each plant's threshold."""
    from client.scene import Scene, Tile
    from shared.wire.messages import TileRef
    from shared.world.spec import load_world

    world = load_world("forest-1000")
    s = 0
    pos = np.column_stack([np.zeros(len(d)), np.zeros(len(d)), d - 1.0]).astype(np.float32)  # eye at z = -1
    n = len(d)
    payload = {"pos": pos, "scale": np.full(n, 0.5, np.float32), "cos": np.ones(n, np.float32),
               "sin": np.zeros(n, np.float32), "species": np.full(n, s)}
    box = np.array([[-5.0, -5.0, 0.0], [5.0, 50.0, d.max() + 5]])
    plants, slices = TileRef(0, 0, 0, "instances"), TileRef(0, 0, 0, "horizon")
    scene = Scene(world, lod, levels=4)
    scene.tiles[plants] = Tile(plants, 2, payload, 0, box)
    scene.tiles[slices] = Tile(slices, 2, None, 0, box)
    scene.set_tileset([[0, 0, 0, "instances", 2, 0.0], [0, 0, 0, "horizon", 2, 0.0]])

    def thresholds(frame):
        out = {}
        for r in frame.billboards[s]:
            for z, t in ([] if r is None else zip(r[:, 2], r[:, 6])):
                out[round(float(z) + 1.0, 3)] = max(out.get(round(float(z) + 1.0, 3), 0.0), float(t))
        return out
    return scene, slices, thresholds


def test_a_plant_is_tested_where_its_slices_hold_it():
    """The middle of its crown, moved onto the plane of the slab of the set facing the eye that
    holds it; without slices on hand, where it stands."""
    from types import SimpleNamespace
    from shared.render.slice_cut import on_slabs
    xs, zs = [8.3, 25.0, 41.7], [8.3, 25.0, 41.7]
    corners = [np.array([[x, 0, 0], [x, 0, 50], [x, 20, 50], [x, 20, 0]]) for x in xs] + \
              [np.array([[0, 0, z], [50, 0, z], [50, 20, z], [0, 20, z]]) for z in zs]
    normals = [[-1.0, 0, 0]] * 3 + [[0, 0, 1.0]] * 3
    slices = SimpleNamespace(corners=np.array(corners), normals=np.array(normals))
    pos = np.array([[20.0, 1.0, 30.0], [20.0, 1.0, 30.0], [3.0, 0.0, 47.0]])
    eyes = np.array([[-60.0, 5.0, 28.0], [22.0, 5.0, -70.0], [-60.0, 5.0, 28.0]])
    out = np.array([on_slabs(p[None], np.array([10.0]), e, [slices])[0] for p, e in zip(pos, eyes)])
    # all at once, from two tiles (the second without slices): the same, and the second's as they stand
    both = on_slabs(np.vstack([pos[:1], pos[:1]]), np.array([10.0, 10.0]), eyes[0], [slices, None], np.array([0, 1]))
    assert both[0] == pytest.approx(out[0]) and both[1] == pytest.approx([20.0, 6.0, 30.0])
    # seen along x: x onto the middle slab's plane (25); along z: z onto the one at 25; the third
    # plant, near the tile's edge, onto the first slab (8.3)
    assert out[0] == pytest.approx([25.0, 6.0, 30.0]) and out[1] == pytest.approx([20.0, 6.0, 25.0])
    assert out[2] == pytest.approx([8.3, 5.0, 47.0])
    assert on_slabs(pos[:1], np.array([10.0]), eyes[0], [None])[0] == pytest.approx([20.0, 6.0, 30.0])


def test_plants_of_a_sliced_tile_give_way_to_its_slices_in_time():
    """The cut in time: a still eye draws each plant whole or not at all; once it has moved more than
    half a step the plants between the old sphere and the new one fade in over slice_fade_s, and
    then are whole; the slices are handed the same cut."""
    from shared.render.camera import Camera
    from shared.world.tiles import LodConfig

    lod = LodConfig()
    focal = 665.0
    scene0, _, _ = _sliced_tile_scene(lod, np.array([1.0]))
    b = lod.far_boundary(focal, scene0.world.tile_size)
    from shared.render.slice_cut import cut_step
    step = cut_step(lod, focal, scene0.world.tile_size)
    assert step == pytest.approx(lod.slice_fade * b / 4)
    d = np.array([b - 3.0, b - 0.5 * step, b + 0.5, b + 3.0])
    scene, slices, thresholds = _sliced_tile_scene(lod, d)

    def frame(z, now):
        view = Camera(position=(0.0, 0.0, z), target=(0.0, 0.0, 10.0), fov=60.0, far=5000.0)
        return scene.frame(view.position, view.projection(1.0) @ view.view(), focal, now=now)
    f = frame(-1.0, 0.0)
    assert thresholds(f) == {round(float(d[0]), 3): 0.5, round(float(d[1]), 3): 0.5}  # nearer than b: whole
    assert f.slice_cut.t == 1.0 and f.slice_cut.width == 0.0 and f.slice_cut.start == pytest.approx(b)
    assert f.sliced == {slices}
    assert thresholds(frame(-1.0, 10.0)) == thresholds(f)          # still: settled
    # 0.8 step toward the plants: the one just beyond b comes in over the fade, the others stay
    z = -1.0 + 0.8 * step
    thr = [thresholds(frame(z, 20.0 + dt)) for dt in (0.0, 0.5 * lod.slice_fade_s, 2 * lod.slice_fade_s)]
    key = round(float(d[2]), 3)
    assert key not in thr[0]
    assert thr[1][key] == pytest.approx(0.75)
    assert thr[2][key] == 0.5 and round(float(d[3]), 3) not in thr[2]
    assert all(t[round(float(d[0]), 3)] == 0.5 for t in thr)
    # by distance (slice_fade_s 0): the band's ramp about the eye, as before
    from dataclasses import replace
    scene.lod = replace(lod, slice_fade_s=0.0)
    f = frame(-1.0, 30.0)
    lo, hi = lod.slice_band(focal, scene.world.tile_size)
    assert (f.slice_cut.start, f.slice_cut.width, f.slice_cut.t) == pytest.approx((lo, hi - lo, 1.0))


def test_plants_of_a_tile_the_slice_band_meets_fade_into_its_slices():
    """By distance (slice_fade_s 0): streamed as plants and slices, each plant's threshold rises
    over the band by its distance, none is drawn beyond it, the slices are marked for the
    per-fragment ramp; and without the slices on hand (or for the benchmarks' references) the
    plants stay whole."""
    from shared.world.tiles import LodConfig

    lod = LodConfig(slice_fade_s=0.0)
    focal = 665.0
    scene0, _, _ = _sliced_tile_scene(lod, np.array([1.0]))
    world = scene0.world
    b = lod.far_boundary(focal, world.tile_size)
    w = lod.slice_fade * b
    s = 0
    d = np.array([b - w, b - 0.25 * w, b, b + 0.25 * w, b + w])  # before, in and beyond the band
    n = len(d)
    scene, slices, thresholds = _sliced_tile_scene(lod, d)
    on_hand = scene.tiles.pop(slices)
    view = Camera(position=(0.0, 0.0, -1.0), target=(0.0, 0.0, 10.0), fov=60.0, far=5000.0)
    vp = view.projection(1.0) @ view.view()

    # the slices not yet on hand: every plant whole, no ramp
    alone = scene.frame(view.position, vp, focal)
    assert len(thresholds(alone)) == n and not alone.sliced
    scene.tiles[slices] = on_hand
    frame = scene.frame(view.position, vp, focal)
    thr = thresholds(frame)
    assert list(lod.slice_fade_t(d, focal, world.tile_size)) == pytest.approx([0.0, 0.25, 0.5, 0.75, 1.0])
    # each plant is tested at the middle of its crown (shared.render.slice_cut.on_slabs; no slabs on hand here)
    t = lod.slice_fade_t(np.hypot(d, 0.25 * scene.heights[s]), focal, world.tile_size)
    for di, ti in zip(d[:4], t[:4]):
        assert thr[round(float(di), 3)] == pytest.approx(max(0.5 + 0.5 * ti, 0.5), abs=1e-6)
    assert round(float(d[4]), 3) not in thr  # beyond the band: slices only
    assert frame.sliced == {slices}
    assert (frame.slice_cut.start, frame.slice_cut.width) == pytest.approx((b - w / 2, w))
    assert frame.slice_cut.new == pytest.approx(view.position) and frame.slice_cut.t == 1.0
    assert dict(frame.horizon)[slices] == 0.5  # the ramp is per fragment, not the tile's threshold
    # the references: plants whole, the slices left out
    ref = scene.frame(view.position, vp, focal, slices=False)
    assert len(thresholds(ref)) == n and not ref.sliced and slices not in dict(ref.horizon)
