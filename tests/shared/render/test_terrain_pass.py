"""Terrain pass: the forest floor, and lakes drawn as a flat water surface."""
import numpy as np
import moderngl

from shared.gl.target import OffscreenTarget
from shared.render.camera import Camera
from shared.render.lighting import Light
from shared.render.passes.terrain import TerrainPass
from shared.render.passes.view import view_uniforms
from shared.world.spec import load_world
from shared.world.terrain import height


def lake_from_above(ctx, world, txs, tzs, altitude, offset, fov, size):
    """(size, size, 3) int picture of the terrain tiles txs x tzs seen from ``altitude`` m above the
    water, over the first basin (``offset`` m south of its centre), and the camera."""
    bx, bz, _, _ = world.terrain.basins[0]
    tp = TerrainPass(ctx)
    tiles = [tp.upload(world, 0, tx, tz) for tx in txs for tz in tzs]
    cam = Camera(position=(bx, world.water_level + altitude, bz + offset), target=(bx, world.water_level, bz),
                 fov=fov, near=1.0, far=1000.0)
    with OffscreenTarget(ctx, (size, size), samples=0) as t:
        t.use(clear=(0, 0, 0, 1))
        ctx.enable(moderngl.DEPTH_TEST)
        tp.begin(view_uniforms(cam, Light(), 1.0))
        for g in tiles:
            tp.draw(g)
        img = t.read()[..., :3].astype(int)
    tp.release_all()
    return img, cam


def test_ground_under_the_water_level_is_a_flat_blue_lake(gl_ctx):
    world = load_world("mixed-300")
    bx, bz, radius, _ = world.terrain.basins[0]
    assert float(height(world, bx, bz)) < world.water_level  # the basin's floor is under water
    img, _ = lake_from_above(gl_ctx, world, (-3, -2, -1), (-2, -1, 0), 120.0, 1.0, 60.0, 96)
    centre = img[44:52, 44:52].reshape(-1, 3).mean(0)
    corner = img[:6, :6].reshape(-1, 3).mean(0)  # about 70 m from the centre: dry ground
    assert centre[2] > centre[1], f"the lake should read blue, got {centre}"
    assert corner[1] > corner[2], f"the ground around it should read green, got {corner}"


def test_the_shore_follows_the_ground_not_the_grid(gl_ctx):
    """The water's edge lies where the ground crosses the water level, not along whole mesh cells.

    Seen from straight above, each pixel's water/land call is compared with the terrain's own
    height at the point the pixel sees on the water plane: along the shore they agree but for the
    mesh's linear interpolation. (A depth clamped at the vertices floods every triangle touching water:
    a stair-stepped shore, several times the mismatch.)
    """
    world = load_world("mixed-300")
    size = 160
    img, cam = lake_from_above(gl_ctx, world, range(-4, 1), range(-3, 2), 150.0, 0.01, 50.0, size)
    rendered = img[..., 2] > 0.7 * img[..., 1]  # water, shallow too, is blue-green; moss has half the blue
    # the point of the water plane each pixel centre sees (row 0 is the top of the picture)
    inv = np.linalg.inv(cam.projection(1.0) @ cam.view())
    ij = (np.arange(size) + 0.5) / size * 2 - 1
    nx, ny = np.meshgrid(ij, ij[::-1])
    pts = []
    for d in (-1.0, 1.0):
        p = np.stack([nx, ny, np.full_like(nx, d), np.ones_like(nx)], -1) @ inv.T
        pts.append(p[..., :3] / p[..., 3:])
    s = (world.water_level - pts[0][..., 1]) / (pts[1][..., 1] - pts[0][..., 1])
    hit = pts[0] + s[..., None] * (pts[1] - pts[0])
    truth = height(world, hit[..., 0].ravel(), hit[..., 2].ravel()).reshape(size, size) < world.water_level
    assert truth.mean() > 0.05 and (~truth).mean() > 0.05, "the view should hold both lake and shore"
    # the mismatch measured over the shore band only (where either call is uncertain is a few pixels wide)
    shore = np.zeros_like(truth)
    for dy in (-3, 0, 3):
        for dx in (-3, 0, 3):
            shore |= np.roll(np.roll(truth, dy, 0), dx, 1) != truth
    wrong = (rendered != truth) & shore
    # measured: 6 % of the band wrong with the signed depth, 18 % with a clamped one
    assert wrong.sum() / shore.sum() < 0.12, f"{wrong.sum()} of {shore.sum()} shore pixels wrong"


def test_dry_tiles_are_drawn_without_the_water_and_look_the_same(gl_ctx):
    """A tile wholly above the water level gets the program without water (llvmpipe would shade
    the water of every fragment too); its picture is the water program's, and a tile of the lake
    keeps the water."""
    world = load_world("mixed-300")
    bx, bz, _, _ = world.terrain.basins[0]
    tp = TerrainPass(gl_ctx)
    try:
        lake = tp.upload(world, 0, int(np.floor(bx / world.tile_size)), int(np.floor(bz / world.tile_size)))
        far = tp.upload(world, 0, 30, 30)
        assert lake.wet and not far.wet
        cx = cz = 30.5 * world.tile_size
        ground = float(height(world, cx, cz))
        cam = Camera(position=(cx, ground + 35.0, cz - 5.0), target=(cx, ground, cz), fov=60, near=1.0, far=1000.0)

        def picture():
            with OffscreenTarget(gl_ctx, (96, 96), samples=0) as t:
                t.use(clear=(0, 0, 0, 1))
                gl_ctx.enable(moderngl.DEPTH_TEST)
                tp.begin(view_uniforms(cam, Light(), 1.0))
                tp.draw(far)
                return t.read()[..., :3].astype(int)
        dry = picture()
        far.wet = True  # the same tile through the water program
        wet = picture()
        assert (dry.sum(-1) > 0).mean() > 0.5
        assert np.abs(dry - wet).max() <= 1
    finally:
        tp.release_all()
