"""Canopy surfaces: baked from a tile's plants, drawn instead of them from above, never from below."""
import numpy as np
import pytest

from server.bake.cloud_baker import build_cloud
from shared.cloud.cards import CARD_PAD
from shared.cloud.params import CHAIN_OVERRIDES
from shared.gl.target import OffscreenTarget
from shared.plant.generator import generate
from shared.render.camera import Camera
from shared.render.lighting import Light
from shared.wire.messages import TileRef
from shared.world.far_tile import FarTile, merge_far_tile
from shared.world.spec import load_world
from shared.world.tiles import LodConfig
from client.renderer import ForestRenderer, RenderOptions
from client.scene import Frame, Scene, Tile

FOCAL = 665.0


@pytest.fixture(scope="module")
def setup(gl_ctx):
    m = generate("hazel", detail=0.5)
    cloud = build_cloud(m, ctx=gl_ctx, n_billboards=24, atlas_size=512, **CHAIN_OVERRIDES)  # as the server's chain
    r = ForestRenderer(gl_ctx)
    r.set_species([m], [[cloud]], [cloud])
    rng = np.random.default_rng(0)
    # a 3 x 3 grove of shrubs on flat ground at x, z in [0, 12] and a clearing beside it
    g = np.stack(np.meshgrid(np.arange(3) * 5.0 + 1.0, np.arange(3) * 5.0 + 1.0), -1).reshape(-1, 2)
    pos = np.column_stack([g[:, 0], np.zeros(len(g)), g[:, 1]])
    tile = merge_far_tile([cloud], pos, rng.uniform(0, 6.28, len(g)), np.ones(len(g)), np.zeros(len(g), int))
    tile.card_margin = CARD_PAD / cloud.meta["texels_per_metre"]  # how far the cards reach past the leaves
    yield r, tile
    r.close()


def top_view(gl_ctx, renderer, frame, opt, size=96):
    cam = Camera(position=(6.0, 60.0, 6.0), target=(6.0, 0.0, 6.01), fov=20.0, near=1.0, far=200.0)
    with OffscreenTarget(gl_ctx, (size, size)) as t:
        t.use(clear=(0, 0, 0, 1))
        renderer.draw(frame, cam, Light(), 1.0, opt)
        return t.read()[..., :3].astype(int)


def test_surface_covers_what_the_plants_cover_seen_from_above(gl_ctx, setup):
    renderer, tile = setup
    ref = TileRef(0, 0, 0, "far")
    renderer.upload("far", ref, tile)
    renderer.bake_surface(ref, tile, 128)
    g = renderer.surfaces[ref]
    assert g is not None and renderer.has_surface(ref)
    lo, hi = tile.bounds
    # tile bounds are the cards', which reach CARD_PAD texels past the covered texels
    assert hi[1] - tile.card_margin - 0.6 <= g.bounds[1, 1] <= hi[1] + 0.6, "the surface reaches the crowns' top"
    assert lo[1] <= g.top <= g.bounds[1, 1]
    opt = RenderOptions(terrain=False, horizon=False, occlusion=False, shadows=False, fog_density=0.0, surfaces=True)
    empty = top_view(gl_ctx, renderer, Frame([None], [[None]]), opt)
    plants = top_view(gl_ctx, renderer, Frame([None], [[None]], far=[(ref, 0.5)]), opt)
    surface = top_view(gl_ctx, renderer, Frame([None], [[None]], surfaces=[(ref, 1.0)], surface_ramp=(0.0, 1.0, 0.0, 1.0)), opt)
    off = top_view(gl_ctx, renderer, Frame([None], [[None]], surfaces=[(ref, 1.0)], surface_ramp=(0.0, 1.0, 0.0, 1.0)),
                   RenderOptions(**{**vars(opt), "surfaces": False}))
    a = np.abs(plants - empty).sum(2) > 30
    b = np.abs(surface - empty).sum(2) > 30
    iou = (a & b).sum() / (a | b).sum()
    print(f"covered: plants {a.mean():.3f}, surface {b.mean():.3f}, IoU {iou:.3f}")
    assert a.mean() > 0.1 and iou > 0.75, "the surface shows the grove where the grove is"
    assert not (np.abs(off - empty).sum(2) > 30).any(), "surfaces off: nothing drawn"
    # lit like the plants: their mean colours agree within a few levels
    assert np.abs(surface[a & b].mean(0) - plants[a & b].mean(0)).max() < 25


def test_colour_lighting_draws_the_surface_with_one_vertex_array_kept(gl_ctx, setup):
    renderer, tile = setup
    ref = TileRef(0, 1, 0, "far")
    renderer.bake_surface(ref, tile, 64)
    g = renderer.surfaces[ref]
    opt = RenderOptions(terrain=False, horizon=False, occlusion=False, shadows=False, fog_density=0.0,
                        surfaces=True, lighting="color")
    frame = Frame([None], [[None]], surfaces=[(ref, 1.0)], surface_ramp=(0.0, 1.0, 0.0, 1.0))
    empty = top_view(gl_ctx, renderer, Frame([None], [[None]]), opt)
    first = top_view(gl_ctx, renderer, frame, opt)
    vao = g.vao_color
    again = top_view(gl_ctx, renderer, frame, opt)
    assert (np.abs(first - empty).sum(2) > 30).mean() > 0.1, "the surface shows in colour lighting"
    assert vao is not None and g.vao_color is vao and np.array_equal(first, again), "one vertex array, same picture"
    renderer.release("far", ref)
    assert not renderer.has_surface(ref)


def test_empty_tile_has_no_surface(gl_ctx, setup):
    renderer, tile = setup
    blank = FarTile(tile.vertices[:0], tile.indices[:0], tile.bounds, 0, tile.layers, {})
    ref = TileRef(0, 5, 5, "far")
    renderer.bake_surface(ref, blank, 64)
    assert renderer.has_surface(ref) and ref not in renderer.surface_boxes(), "baked, with nothing to draw"
    renderer.release("far", ref)
    assert not renderer.has_surface(ref)


def scene_with_tile(eye_y, distance):
    """A middle-ring tile of 5 plants ``distance`` m ahead of an eye at height ``eye_y``, its surface
    on hand with crowns reaching 10 m."""
    world = load_world("forest-1000")
    lod = LodConfig()
    scene = Scene(world, lod)
    n = 5
    pos = np.column_stack([np.linspace(-2, 2, n), np.zeros(n), np.full(n, distance + 2.0)]).astype(np.float32)
    payload = {"pos": pos, "scale": np.ones(n, np.float32), "cos": np.ones(n, np.float32),
               "sin": np.zeros(n, np.float32), "species": np.zeros(n, np.int64)}
    ref = TileRef(0, 0, 1, "instances")
    box = np.array([[-25.0, 0.0, distance], [25.0, 10.0, distance + 50.0]])
    scene.tiles[ref] = Tile(ref, 1, payload, 0, box)
    scene.set_tileset([[0, 0, 1, "instances", 1, distance]])
    view = Camera(position=(0.0, eye_y, 0.0), target=(0.0, eye_y - 0.3 * distance, distance), fov=60.0, far=3000.0)
    frame = scene.frame(view.position, view.projection(1.0) @ view.view(), FOCAL, surfaces={ref: (box, 10.0)})
    rows = [r for r in frame.billboards[0] if r is not None]
    return lod, frame, (np.concatenate(rows) if rows else np.zeros((0, 7)))


def test_from_above_and_far_the_surface_replaces_the_plants():
    lod, frame, rows = scene_with_tile(eye_y=80.0, distance=3 * 45.0)  # every crown top 20 degrees down or more
    assert [s for _, s in frame.surfaces] == [1.0] and len(rows) == 0


def test_from_below_the_crowns_the_plants_stay_and_no_surface_is_drawn():
    lod, frame, rows = scene_with_tile(eye_y=1.7, distance=3 * 45.0)
    assert frame.surfaces == [] and len(rows) == 5
    assert np.all(rows[:, 6] == pytest.approx(0.5)), "plants drawn whole"


def test_in_the_band_plants_thin_as_the_surface_grows_in():
    from shared.plant.species import get_species
    lod = LodConfig()
    b = lod.surface_distance(FOCAL, 50.0)
    top = get_species(load_world("forest-1000").species[0].species).height
    # the middle plant's crown top halfway into the distance band, looked down on steeply
    slant = b + 0.5 * lod.surface_fade * b
    _, frame, rows = scene_with_tile(eye_y=40.0, distance=np.sqrt(slant ** 2 - (40.0 - top) ** 2) - 2.0)
    assert [s for _, s in frame.surfaces] == [1.0]
    assert frame.surface_ramp == pytest.approx((b, lod.surface_fade * b, *lod.surface_dip))
    assert len(rows) == 5 and np.all(np.abs(rows[:, 6] - 0.75) < 0.03), rows[:, 6]


def test_across_the_canopy_at_a_grazing_angle_the_plants_stay():
    """A height field seen edge-on is a draped sheet: the skyline keeps its crowns."""
    lod = LodConfig()
    # 12 m above the crowns' tops, 300 m away: a dip of about 2 degrees, below the ramp
    _, frame, rows = scene_with_tile(eye_y=22.0, distance=300.0)
    assert len(rows) == 5 and np.all(rows[:, 6] == pytest.approx(0.5))
    assert lod.surface_dip[0] > np.degrees(np.arctan(12.0 / 300.0))


def test_surface_distance_follows_the_camera_and_is_clamped():
    lod = LodConfig()
    near = lod.near_distance + lod.band
    assert lod.surface_distance(5000.0, 50.0) == pytest.approx(50.0 / lod.surface_texels * 5000.0 / lod.surface_texel_px)
    assert lod.surface_distance(100.0, 50.0) == near
    assert lod.surface_distance(1e9, 50.0) == lod.far_distance
    lo, hi = lod.surface_dip
    d = 1e3
    drops = d * np.sin(np.radians([90.0, 90.0, -10.0, 0.5 * (lo + hi), lo]))
    t = lod.surface_fade_t(np.array([0.0, d, d, d, d]), drops, 665.0, 50.0)
    assert t == pytest.approx([0.0, 1.0, 0.0, 0.5, 0.0])
    with pytest.raises(ValueError, match="surface_dip"):
        LodConfig(surface_dip=(9.0, 5.0))
    with pytest.raises(ValueError, match="surface_fade"):
        LodConfig(surface_fade=1.5)
    assert LodConfig.from_dict(LodConfig(surface_texels=128).to_dict()).surface_texels == 128


def test_small_plants_stay_plants_under_a_surface():
    """The ground's small plants are not baked into surfaces (client.decode): they keep drawing."""
    world = load_world("mixed-300")
    scene = Scene(world, LodConfig(min_pixels=1.0))  # the fern far off stays above the pixel cull
    small = int(np.argmin(scene.heights))
    tall = int(np.argmax(scene.heights))
    assert not scene.in_surface[small] and scene.in_surface[tall]
    n, distance = 6, 3 * 45.0
    pos = np.column_stack([np.linspace(-2, 2, n), np.zeros(n), np.full(n, distance + 2.0)]).astype(np.float32)
    species = np.array([small, tall] * (n // 2))
    payload = {"pos": pos, "scale": np.ones(n, np.float32), "cos": np.ones(n, np.float32),
               "sin": np.zeros(n, np.float32), "species": species}
    ref = TileRef(0, 0, 1, "instances")
    box = np.array([[-25.0, 0.0, distance], [25.0, 10.0, distance + 50.0]])
    scene.tiles[ref] = Tile(ref, 1, payload, 0, box)
    scene.set_tileset([[0, 0, 1, "instances", 1, distance]])
    view = Camera(position=(0.0, 80.0, 0.0), target=(0.0, 50.0, distance), fov=60.0, far=3000.0)
    frame = scene.frame(view.position, view.projection(1.0) @ view.view(), FOCAL, surfaces={ref: (box, 10.0)})
    drawn = [r for lv in frame.billboards for r in lv if r is not None]
    rows = np.concatenate(drawn) if drawn else np.zeros((0, 7))
    assert [s for _, s in frame.surfaces] == [1.0]
    # the small plants alone are left, whole
    kept_small = sum(len(r) for r in frame.billboards[small] if r is not None)
    kept_tall = sum(len(r) for r in frame.billboards[tall] if r is not None)
    assert kept_tall == 0 and kept_small == n // 2 == len(rows)
    assert np.all(rows[:, 6] == pytest.approx(0.5))
