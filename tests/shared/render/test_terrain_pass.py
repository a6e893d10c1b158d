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


def test_ground_under_the_water_level_is_a_flat_blue_lake(gl_ctx):
    world = load_world("mixed-300")
    bx, bz, radius, _ = world.terrain.basins[0]
    assert float(height(world, bx, bz)) < world.water_level  # the basin's floor is under water
    tp = TerrainPass(gl_ctx)
    tiles = [tp.upload(world, 0, tx, tz) for tx in (-3, -2, -1) for tz in (-2, -1, 0)]
    cam = Camera(position=(bx, world.water_level + 120.0, bz + 1.0), target=(bx, world.water_level, bz),
                 fov=60.0, near=1.0, far=1000.0)
    with OffscreenTarget(gl_ctx, (96, 96), samples=0) as t:
        t.use(clear=(0, 0, 0, 1))
        gl_ctx.enable(moderngl.DEPTH_TEST)
        tp.begin(view_uniforms(cam, Light(), 1.0))
        for g in tiles:
            tp.draw(g)
        img = t.read()[..., :3].astype(int)
    tp.release_all()
    centre = img[44:52, 44:52].reshape(-1, 3).mean(0)
    corner = img[:6, :6].reshape(-1, 3).mean(0)  # about 70 m from the centre: dry ground
    assert centre[2] > centre[1], f"the lake should read blue, got {centre}"
    assert corner[1] > corner[2], f"the ground around it should read green, got {corner}"
