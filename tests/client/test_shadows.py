"""The sun's shadow map, in pixels: plants shadow the ground and each other; the map is cached."""
import numpy as np
import pytest

from server.bake.cloud_baker import build_cloud
from shared.cloud.params import CHAIN_OVERRIDES
from shared.gl.target import OffscreenTarget
from shared.plant.generator import generate
from shared.render.camera import Camera
from shared.render.lighting import Light, sun_direction
from shared.render.passes.shadow_map import fit_shadow_map, in_ring
from shared.world.spec import load_world
from shared.world.terrain import height
from client.renderer import ForestRenderer, RenderOptions
from client.scene import Frame
from shared.wire.messages import TileRef
from shared.world.far_tile import merge_far_tile

SUN = sun_direction(0.0, 40.0)  # from +X: shadows fall toward -X
SIZE = (200, 150)


class Casters:
    """The renderer's view of a caster set (client.shadow_casters.ShadowCasters): fixed rows."""

    def __init__(self, rows, radius=40.0):
        self._rows, self.radius, self.key = rows, radius, rows.tobytes()  # other plants: another map

    def rows(self, basis, center, half, texel):
        return [(0, 0, self._rows)]


@pytest.fixture(scope="module")
def scene(gl_ctx):
    m = generate("hazel", detail=0.5)
    # as the server's chain bakes the clouds the client draws and casts shadows with
    cloud = build_cloud(m, ctx=gl_ctx, n_billboards=24, atlas_size=512, **CHAIN_OVERRIDES)
    r = ForestRenderer(gl_ctx)
    r.set_species([m], [[cloud]], [cloud])
    world = load_world("mixed-300")
    keys = [(0, x, z) for x in (-1, 0) for z in (-1, 0)]
    for k in keys:
        r.upload("terrain", k, (world, *k))
    r.cloud = cloud  # the CPU side, for far tiles merged in a test
    yield r, world, keys
    r.close()


def plant(world, x, z, scale):
    return [x, float(height(world, x, z)), z, scale, 1.0, 0.0, 0.5]


def top_view(world, x, z):
    """Straight down onto (x, z) from 40 m, 30 m across: 6.7 px per metre."""
    y = float(height(world, x, z))
    return Camera(position=(x, y + 40.0, z), target=(x, y, z), up=(0.0, 0.0, -1.0), fov=41.1, near=1.0, far=200.0)


def render(gl_ctx, r, cam, rows, casters_rows=None, shadows=True, sun=SUN):
    rows = np.array(rows, np.float32)
    cast = rows if casters_rows is None else np.array(casters_rows, np.float32)
    opt = RenderOptions(far=False, horizon=False, fog_density=0.0, shadows=shadows)
    with OffscreenTarget(gl_ctx, SIZE, samples=0) as t:
        t.use(clear=(0, 0, 0, 1))
        frame = Frame([None], [[rows if len(rows) else None]], terrain=[(0, x, z) for x in (-1, 0) for z in (-1, 0)],
                      casters=Casters(cast))
        r.draw(frame, cam, Light(sun_dir=sun), SIZE[0] / SIZE[1], opt)
        return t.read()[..., :3].astype(np.float64)


def ground_at(img, dx_m, dz_m, px_per_m=SIZE[1] / 30.0):
    """Mean of a 5x5 pixel patch dx, dz metres from the top view's centre (x right, z down)."""
    cx, cy = SIZE[0] / 2 + dx_m * px_per_m, SIZE[1] / 2 + dz_m * px_per_m
    return img[int(cy) - 2:int(cy) + 3, int(cx) - 2:int(cx) + 3].mean()


def test_tree_shadows_the_ground_under_it_and_not_beside_it(gl_ctx, scene):
    r, world, _ = scene
    cam = top_view(world, 0.0, 0.0)
    tree = [plant(world, 0.0, 0.0, 3.0)]  # a 9 m shrub; sun 40 deg up from +X: shadow to x -4 .. -11
    lit = render(gl_ctx, r, cam, [], casters_rows=tree)   # the tree casts but is not drawn: bare ground
    off = render(gl_ctx, r, cam, [], casters_rows=tree, shadows=False)
    shadow_side, sun_side, across = ground_at(lit, -8.0, 0.0), ground_at(lit, 8.0, 0.0), ground_at(lit, 0.0, 8.0)
    print("ground in the shadow", shadow_side, "sun side", sun_side, "across", across,
          "no shadows", ground_at(off, -8.0, 0.0))
    assert shadow_side < 0.75 * sun_side, "the ground away from the sun, under the crown's shadow, must be darker"
    assert abs(sun_side - ground_at(off, 8.0, 0.0)) < 3 and abs(across - ground_at(off, 0.0, 8.0)) < 3, \
        "ground beside the tree must stay as lit as without shadows"
    assert abs(ground_at(off, -8.0, 0.0) - ground_at(off, 8.0, 0.0)) < 0.1 * sun_side, "the ground itself is even"


def test_a_plant_shadows_another(gl_ctx, scene):
    r, world, _ = scene
    cam = top_view(world, -8.0, 0.0)
    small = [plant(world, -8.0, 0.0, 1.0)]                 # a 3 m shrub inside the big one's shadow
    big = plant(world, 0.0, 0.0, 3.0)
    alone = render(gl_ctx, r, cam, small, casters_rows=small)
    shaded = render(gl_ctx, r, cam, small, casters_rows=small + [big])
    bare = render(gl_ctx, r, cam, [], casters_rows=small + [big])
    crown = np.abs(alone - render(gl_ctx, r, cam, [], casters_rows=small)).sum(2) > 30   # the small plant's pixels
    assert crown.sum() > 100
    a, s = alone[crown].mean(), shaded[crown].mean()
    print("small plant's crown alone", a, "in the big one's shadow", s, "pixels", int(crown.sum()))
    assert s < 0.8 * a, "the plant inside the other's shadow must be darker"
    assert bare[crown].mean() < alone[crown].mean()  # (and its ground is shadowed too)


def test_no_shadows_gives_the_unshadowed_image(gl_ctx, scene):
    r, world, _ = scene
    cam = top_view(world, -4.0, 0.0)
    rows = [plant(world, 0.0, 0.0, 3.0), plant(world, -8.0, 0.0, 1.0)]
    off = render(gl_ctx, r, cam, rows, shadows=False)
    empty = render(gl_ctx, r, cam, rows, casters_rows=np.zeros((0, 7)))   # a map with nothing in it
    on = render(gl_ctx, r, cam, rows)
    assert np.array_equal(off, empty), "without casters the shadow term must change nothing"
    assert np.abs(on - off).mean() > 1.0, "with shadows the picture must differ"


def test_map_is_not_drawn_again_while_the_camera_stays_inside_the_snap_margin(gl_ctx, scene):
    r, world, _ = scene
    rows = [plant(world, 0.0, 0.0, 3.0)]
    y = float(height(world, 0.0, 0.0)) + 40.0
    fit = fit_shadow_map((0.0, y, 0.0), SUN, 40.0, r.shadow_map.size, r.shadow_map.snap_texels)
    step = r.shadow_map.snap_texels * fit.texel
    right = np.asarray(fit.basis[0])   # horizontal: moving along it changes only the map's u
    start = right * (fit.center[0] - right @ (0.0, y, 0.0)) + (0.0, y, 0.0)   # the middle of a snap cell

    def view(d):
        p = start + right * d
        return Camera(position=p, target=p - (0.0, 40.0, 0.0), up=(0.0, 0.0, -1.0), fov=41.1, near=1.0, far=200.0)
    before = r.shadow_map.renders
    for d in (0.0, 0.2 * step, -0.3 * step, 0.45 * step):   # inside half a step either way
        render(gl_ctx, r, view(d), rows)
    assert r.shadow_map.renders == before + 1, "moves inside the snap margin must reuse the cached map"
    render(gl_ctx, r, view(1.5 * step), rows)
    assert r.shadow_map.renders == before + 2, "a move past the margin must draw the map again"
    render(gl_ctx, r, view(1.5 * step), rows, sun=sun_direction(0.0, 30.0))
    assert r.shadow_map.renders == before + 3, "a new sun must draw the map again"


def test_fit_snaps_to_whole_texels():
    a = fit_shadow_map((3.0, 10.0, 7.0), SUN, 150.0, 2048, 64)
    assert a.half == pytest.approx(150.0 + 64 * a.texel) and a.texel * 2048 == pytest.approx(2 * a.half)
    assert np.allclose(np.array(a.center) / (64 * a.texel), np.round(np.array(a.center) / (64 * a.texel)))
    with pytest.raises(ValueError, match="radius"):
        fit_shadow_map((0, 0, 0), SUN, 0.0, 2048, 64)
    with pytest.raises(ValueError, match="sun_dir"):
        fit_shadow_map((0, 0, 0), (0, 0, 0), 10.0, 2048, 64)


def test_far_tile_canopy_darkens_the_ground_under_its_plants_and_not_its_clearing(gl_ctx, scene):
    r, world, _ = scene
    # a dense stand on the tile's west half (x -50 .. -25), nothing on its east half
    rng = np.random.default_rng(1)
    xz = np.column_stack([rng.uniform(-49, -26, 300), rng.uniform(-49, -1, 300)])
    pos = np.column_stack([xz[:, 0], [float(height(world, x, z)) for x, z in xz], xz[:, 1]])
    tile = merge_far_tile([r.cloud], pos, rng.uniform(0, 6.28, 300), np.full(300, 1.5),
                          np.zeros(300, np.int64))
    ref = TileRef(0, -1, -1, "far")
    r.upload("far", ref, tile)
    sun = sun_direction(0.0, 75.0)
    cam = Camera(position=(-25.0, 80.0, -25.0), target=(-25.0, 0.0, -25.0), up=(0.0, 0.0, -1.0), fov=40.0,
                 near=1.0, far=300.0)
    frames = {}
    for shadows in (False, True):
        opt = RenderOptions(far=False, horizon=False, fog_density=0.0, shadows=shadows)
        with OffscreenTarget(gl_ctx, SIZE, samples=0) as t:
            t.use(clear=(0, 0, 0, 1))
            r.draw(Frame([None], [[None]], terrain=[ref.key]), cam, Light(sun_dir=sun), SIZE[0] / SIZE[1], opt)
            frames[shadows] = t.read()[..., :3].astype(np.float64)
    r.release("far", ref)
    w = SIZE[0]
    stand = frames[True][20:-20, w // 2 - 60:w // 2 - 15].mean() / frames[False][20:-20, w // 2 - 60:w // 2 - 15].mean()
    open_ = frames[True][20:-20, w // 2 + 15:w // 2 + 60].mean() / frames[False][20:-20, w // 2 + 15:w // 2 + 60].mean()
    print("ground under the stand / without", stand, "in the clearing", open_)
    assert stand < 0.85, "the ground under a far tile's stand must be darker than without its canopy"
    assert open_ > 0.97, "the far tile's clearing must stay lit"


def test_a_sun_that_moves_less_than_its_step_keeps_the_fit():
    from shared.render.passes.shadow_map import SUN_STEP_DEG
    a = fit_shadow_map((0, 0, 0), sun_direction(30.0, 40.0), 150.0, 1024, 32)
    assert fit_shadow_map((0, 0, 0), sun_direction(30.0 + 0.3 * SUN_STEP_DEG, 40.0), 150.0, 1024, 32).key == a.key
    assert fit_shadow_map((0, 0, 0), sun_direction(30.0, 40.0 + 1.2 * SUN_STEP_DEG), 150.0, 1024, 32).key != a.key


def test_in_ring_measures_across_the_ground_as_the_shader_does():
    boxes = np.array([[[-5.0, -50.0, -5.0], [5.0, 50.0, 5.0]],       # around the eye
                      [[38.0, 0.0, -1.0], [45.0, 9.0, 1.0]],         # its near side 38 m away
                      [[30.0, 0.0, 30.0], [40.0, 9.0, 40.0]],        # its nearest corner 42.4 m away
                      [[-60.0, 0.0, 0.0], [-45.0, 9.0, 1.0]]])
    eye = (0.0, 30.0, 0.0)   # height does not count
    assert in_ring(eye, boxes, 40.0, slack=0.0).tolist() == [True, True, False, False]
    assert in_ring(eye, boxes, 40.0, slack=3.0).tolist() == [True, True, True, False]
    assert not in_ring(eye, boxes, 0.0).any(), "no map: nothing in its ring"
    with pytest.raises(ValueError, match="boxes"):
        in_ring(eye, boxes.reshape(-1, 3), 40.0)


def test_terrain_beyond_the_ring_is_drawn_without_the_lookup_and_looks_the_same(gl_ctx, scene):
    """The ground under the tree's shadow, seen from afar: the ring's edge is 5 m off, so the program
    without the lookup must give the picture the shadowed one gives there (nothing)."""
    r, world, keys = scene
    cam = top_view(world, 0.0, 0.0)
    tree = [plant(world, 0.0, 0.0, 3.0)]
    tp = r.terrain_pass
    near = render(gl_ctx, r, cam, [], casters_rows=tree)
    assert (False, True, False) in tp.programs, "within the ring: the shadowed program"
    r.shadow_map.invalidate()
    rows = np.array(tree, np.float32)
    frame = Frame([None], [[None]], terrain=keys, casters=Casters(rows, radius=1.0))
    far_cam = Camera(position=(0.0, 60.0, 90.0), target=(0.0, 0.0, 0.0), fov=41.1, near=1.0, far=400.0)
    pictures = []
    tp.programs.clear()   # (compiled programs stay cached by the loader)
    for program in (tp.program, lambda wet, shadowed, canopy: type(tp).program(tp, wet, True, canopy)):
        tp.program = program
        for g in r.terrain.values():   # each tile's vertex arrays belong to the programs they were made for
            for vao in g.vaos.values():
                vao.release()
            g.vaos.clear()
        with OffscreenTarget(gl_ctx, SIZE, samples=0) as t:
            t.use(clear=(0, 0, 0, 1))
            r.draw(frame, far_cam, Light(sun_dir=SUN), SIZE[0] / SIZE[1],
                   RenderOptions(far=False, horizon=False, fog_density=0.0))
            pictures.append(t.read()[..., :3].astype(int))
        if len(pictures) == 1:
            assert {shadowed for _, shadowed, _ in tp.programs} == {False}, "beyond the ring: no lookup"
    del tp.program
    assert (pictures[0].sum(-1) > 0).mean() > 0.3 and np.array_equal(pictures[0], pictures[1])
    assert near.std() > 0


def test_horizon_slices_are_drawn_by_programs_without_the_shadow_lookup(gl_ctx):
    """They lie beyond the map and are never given it: the lookup is compiled out, not skipped
    at run time (llvmpipe paid for it anyway)."""
    from shared.render.passes.billboards import BillboardPass
    horizon, clouds = BillboardPass(gl_ctx, slice_sets=True, relight=True), BillboardPass(gl_ctx, instanced=True)
    assert "m_shadow" in clouds.programs["normal"]
    assert not any("m_shadow" in p for p in horizon.programs.values())
    horizon.release_all(), clouds.release_all()
