"""The renderer works out the horizon's lighting atlases again when the sun moves, a few a frame, nearest first."""
import pytest

from client.renderer import ForestRenderer, RenderOptions
from client.scene import Frame, TileRef
from shared.gl.target import OffscreenTarget
from shared.render.camera import Camera
from shared.render.lighting import Light


@pytest.fixture(scope="module")
def horizon_tile(bake_oak_horizon):
    return bake_oak_horizon(n=30, seed=2, detail=0.2, atlas=128, texels=64)


def test_relight_a_few_a_frame_nearest_first_and_again_for_a_new_sun(gl_ctx, horizon_tile):
    r = ForestRenderer(gl_ctx)
    keys = [TileRef(0, i, 0, "horizon") for i in range(3)]
    try:
        for k in keys:
            r.upload("horizon", k, horizon_tile)
        frame = Frame([], [], horizon=[(k, 0.5) for k in keys])  # nearest first, as the scene lists them
        cam = Camera(position=(25, 20, -60), target=(25, 8, 25), fov=50, near=5, far=1000)
        opt = RenderOptions(terrain=False, shadows=False, relight_per_frame=2)  # not the default: a test of the limit
        # the tiles were relit as they were uploaded, for the default sun; this one is elsewhere
        assert all(r.horizon_pass.is_relit(r.horizon[k], Light()) for k in keys)
        assert r.horizon_pass.relit_count == 3
        sun = Light(sun_dir=(0.2, 0.7, 0.5))

        def draw(light, o=opt):
            with OffscreenTarget(gl_ctx, (96, 64), samples=0) as t:
                t.use(clear=(0, 0, 0, 0))
                r.draw(frame, cam, light, 1.5, o)

        def relit(light):
            return [r.horizon_pass.is_relit(r.horizon[k], light) for k in keys]

        draw(sun)
        assert relit(sun) == [True, True, False]
        draw(sun)
        assert relit(sun) == [True, True, True] and r.horizon_pass.relit_count == 6
        draw(sun)
        assert r.horizon_pass.relit_count == 6  # nothing stale: nothing worked out again
        # colour-only frames have no use for it
        turned = Light(sun_dir=(0.5, 0.5, 0.7))
        draw(turned, RenderOptions(terrain=False, shadows=False, lighting="color"))
        assert relit(turned) == [False, False, False]
        draw(turned, RenderOptions(terrain=False, shadows=False, relight_per_frame=-1))
        assert relit(turned) == [True, True, True] and r.horizon_pass.relit_count == 9
    finally:
        r.close()
