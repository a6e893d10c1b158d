"""Occlusion from the last frame's depth, in real pixels: a far tile behind a wall is not drawn,
one in view is, the picture is the same; the scene leaves out middle-ring tiles the test hides."""
import numpy as np
import pytest

from client.profiler import PassProfiler
from client.renderer import ForestRenderer, RenderOptions
from client.row_clip import MAX_MOVE, RowClipper
from client.scene import Frame, Scene, Tile
from server.bake.cloud_baker import build_cloud
from shared.cloud.params import CHAIN_OVERRIDES
from shared.gl.target import OffscreenTarget
from shared.plant.generator import generate
from shared.render.camera import Camera
from shared.render.lighting import Light
from shared.wire.messages import TileRef
from shared.world.far_tile import merge_far_tile
from shared.world.spec import load_world
from shared.world.tiles import MIDDLE, NEAR, LodConfig
from tests.client.test_crossfade import ellipsoid as boulder

SIZE = (160, 160)
CAM = Camera(position=(0.0, 1.5, 10.0), target=(0.0, 1.5, 0.0), fov=40, near=0.1, far=200)
# the boulder scaled 6 at z = 5: its top at 2.2 m, 5 m from the eye; over it the eye sees 4.3 m high 20 m away
WALL = np.array([[0.0, -11.9, 5.0, 6.0, 1.0, 0.0, 1.0]], np.float32)
BEHIND, IN_VIEW = TileRef(0, 0, 0, "far"), TileRef(0, 1, 0, "far")
OPT = dict(terrain=False, horizon=False, fog_density=0.0, shadows=False, clip_hidden=False)


@pytest.fixture(scope="module")
def setup(gl_ctx):
    m = generate("hazel", detail=0.5)
    cloud = build_cloud(m, ctx=gl_ctx, n_billboards=12, atlas_size=256, **CHAIN_OVERRIDES)
    r = ForestRenderer(gl_ctx)
    r.set_species([m, boulder()], [[cloud], [cloud]], [cloud, cloud])   # 0 the hazel, 1 the wall
    rng = np.random.default_rng(1)
    for ref, y in ((BEHIND, 0.0), (IN_VIEW, 5.5)):  # a grove 20 m away, on the ground and (seen) above the wall
        pos = np.column_stack([rng.uniform(-2, 2, 6), np.full(6, y), rng.uniform(-12, -8, 6)])
        tile = merge_far_tile([cloud, cloud], pos, rng.uniform(0, 6.28, 6), np.full(6, 0.5), np.zeros(6, int))
        assert tile.bounds[1, 1] < (4.0 if y == 0 else 99) and tile.bounds[0, 1] > (-1 if y == 0 else 4.4)
        r.upload("far", ref, tile)
    yield r
    r.close()


def draw(gl_ctx, renderer, occlusion, cams=(CAM, CAM)):
    """Draw the wall and both far tiles from each camera in turn; the last frame's picture, far
    pass fragments and stats."""
    f = Frame([None, WALL], [[None], [None]], far=[(BEHIND, 0.5), (IN_VIEW, 0.5)])
    prof = PassProfiler(gl_ctx)
    opt = RenderOptions(occlusion=occlusion, **OPT)
    with OffscreenTarget(gl_ctx, SIZE, samples=0) as t:
        for cam in cams:
            prof.reset()
            t.use(clear=(0, 0, 0, 1))
            st = renderer.draw(f, cam, Light(), 1.0, opt, profiler=prof)
        img = t.read()[..., :3].astype(int)
    frags = prof.passes["far"].fragments
    prof.release()
    return img, frags, st


def test_a_far_tile_behind_the_wall_is_not_drawn_and_the_picture_is_the_same(gl_ctx, setup):
    whole, frags_whole, st_whole = draw(gl_ctx, setup, occlusion=False)
    cut, frags_cut, st = draw(gl_ctx, setup, occlusion=True)
    print(f"far fragments {frags_whole} -> {frags_cut}; clipped {st.clipped}")
    assert st_whole.tiles["far"] == 2 and st_whole.clipped["far"] == 0
    assert st.tiles["far"] == 1 and st.clipped["far"] == 1, "the tile behind the wall is left out, the other drawn"
    assert 0 < frags_cut < 0.75 * frags_whole
    assert np.array_equal(cut, whole), "what was left out was hidden"
    assert (np.abs(whole - draw(gl_ctx, setup, occlusion=False, cams=(CAM,))[0]).max(2) > 8).sum() == 0
    grove = draw(gl_ctx, setup, occlusion=False)[0]
    assert (np.abs(grove[:SIZE[1] // 2] - np.array([0, 0, 0])).max(2) > 8).sum() > 20, "the grove above the wall shows"


def test_the_first_frame_and_one_after_a_long_move_draw_every_tile(gl_ctx, setup):
    setup.row_clip.forget()
    _, _, first = draw(gl_ctx, setup, occlusion=True, cams=(CAM,))
    assert first.tiles["far"] == 2, "no depth from a last frame: nothing is hidden"
    moved = Camera(position=(0.0, 1.5, 10.0 + 1.5 * MAX_MOVE), target=(0.0, 1.5, 0.0), fov=40, near=0.1, far=200)
    _, _, st = draw(gl_ctx, setup, occlusion=True, cams=(CAM, moved))
    assert st.tiles["far"] == 2 and st.clipped["far"] == 0


def test_boxes_against_the_last_depth(gl_ctx, setup):
    rc = setup.row_clip
    rc.forget()   # no backoff left from the frames before
    draw(gl_ctx, setup, occlusion=True, cams=(CAM,))    # leaves the wall's depth
    assert rc.begin(CAM.view(), CAM.projection(1.0), CAM.position, CAM.forward, SIZE)
    lo = np.array([[-1.0, 0.0, -11.0], [-1.0, 0.0, 6.0], [-1.0, 5.0, -11.0], [-1.0, 0.0, 9.0], [80.0, 0.0, -11.0]])
    size = np.array([2.0, 2.0, 2.0])
    hidden = rc.boxes(lo, lo + size)
    # behind the wall; in front of it; above its line; through the eye's plane; off the screen
    assert hidden.tolist() == [True, False, False, False, False]
    with pytest.raises(ValueError, match="lo"):
        rc.boxes(lo, lo[:2])
    assert not RowClipper(gl_ctx).boxes(lo, lo + size).any(), "no last frame: nothing hidden"


def test_the_scene_leaves_out_middle_ring_tiles_the_test_hides_never_the_near_ring():
    scene = Scene(load_world("forest-1000"), LodConfig())
    rows = []
    for x, lod in ((0, NEAR), (1, MIDDLE)):
        pos = np.array([[x * 30.0, 0.0, 40.0]], np.float32)
        payload = {"pos": pos, "scale": np.ones(1, np.float32), "cos": np.ones(1, np.float32),
                   "sin": np.zeros(1, np.float32), "species": np.zeros(1, np.int64)}
        ref = TileRef(0, x, 1, "instances")
        scene.tiles[ref] = Tile(ref, lod, payload, 0, np.array([pos[0] - 5, pos[0] + 15]))
        rows.append([0, x, 1, "instances", lod, 40.0])
    scene.set_tileset(rows)
    cam = Camera(position=(15.0, 10.0, 0.0), target=(15.0, 8.0, 40.0), fov=60.0, far=3000.0)
    vp = cam.projection(1.0) @ cam.view()
    asked = []

    def everything_hidden(lo, hi):
        asked.append(len(lo))
        return np.ones(len(lo), bool)

    def count(frame):
        return sum(len(r) for rows in (frame.geometry, *frame.billboards) for r in rows if r is not None)

    seen = scene.frame(cam.position, vp, 665.0)
    hidden = scene.frame(cam.position, vp, 665.0, everything_hidden)
    assert asked == [1] and seen.occluded == 0 and count(seen) == 2, "only the middle ring's tile is tested"
    assert hidden.occluded == 1 and count(hidden) == 1, "the near tile's plant stays, the middle one's goes"


def test_the_renderer_offers_the_scene_the_test_of_the_last_frame(gl_ctx, setup):
    """ForestRenderer.occluded, as the app calls it before Scene.frame: the wall's depth hides a box
    behind it, not one above its line; with occlusion off, or no depth read yet, there is no test."""
    opt = RenderOptions(occlusion=True, **OPT)
    setup.row_clip.forget()
    with OffscreenTarget(gl_ctx, SIZE, samples=0) as t:
        t.use(clear=(0, 0, 0, 1))
        assert setup.occluded(CAM, 1.0, opt) is None, "no last frame"
        setup.draw(Frame([None, WALL], [[None], [None]]), CAM, Light(), 1.0, opt)
        t.use(clear=(0, 0, 0, 1))
        test = setup.occluded(CAM, 1.0, opt)
        lo = np.array([[-1.0, 0.0, -11.0], [-1.0, 5.0, -11.0]])
        assert test(lo, lo + 2.0).tolist() == [True, False]
        assert setup.occluded(CAM, 1.0, RenderOptions(occlusion=False, **OPT)) is None, "off: no test"


def test_ground_the_last_frame_hides_whole_is_not_drawn_and_the_picture_is_the_same(gl_ctx, setup):
    """Four terrain tiles about the eye, a wall filling the view: the two tiles ahead, wholly behind
    it in the last frame's depth, are left out of the second frame; the two the eye stands on are
    drawn; the picture is the one drawn without the test. Without the wall every tile is drawn."""
    from shared.world.terrain import height
    world = load_world("mixed-300")
    keys = [(0, x, z) for x in (-1, 0) for z in (-1, 0)]      # x and z in -50 .. 50 m, the eye at z = 10
    try:
        for k in keys:
            setup.upload("terrain", k, (world, *k))
        y = float(height(world, 0.0, 10.0)) + 1.5
        cam = Camera(position=(0.0, y, 10.0), target=(0.0, y, 0.0), fov=40, near=0.1, far=300)
        wall = np.array([[0.0, y - 11.1, 5.0, 6.0, 1.0, 0.0, 1.0]], np.float32)   # its top 3 m over the eye, 0.8 m ahead

        def frame_with(rows, occlusion):
            f = Frame([None, rows], [[None], [None]], terrain=list(keys))
            opt = RenderOptions(occlusion=occlusion, **{**OPT, "terrain": True})
            with OffscreenTarget(gl_ctx, SIZE, samples=0) as t:
                for _ in range(2):
                    t.use(clear=(0, 0, 0, 1))
                    st = setup.draw(f, cam, Light(), 1.0, opt)
                return t.read()[..., :3].astype(int), st
        whole, st_whole = frame_with(wall, False)
        cut, st = frame_with(wall, True)
        print(f"terrain tiles drawn {st_whole.tiles['terrain']} -> {st.tiles['terrain']}; clipped {st.clipped}")
        assert st_whole.tiles["terrain"] == 4 and st_whole.clipped["terrain"] == 0
        assert st.clipped["terrain"] == 2 and st.tiles["terrain"] == 2, "the tiles ahead, behind the wall"
        assert np.array_equal(cut, whole)
        _, open_view = frame_with(np.zeros((0, 7), np.float32), True)
        assert open_view.tiles["terrain"] == 4 and open_view.clipped["terrain"] == 0
    finally:
        for k in keys:
            setup.release("terrain", k)
