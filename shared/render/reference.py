"""Reference renders of a plant model: fixed named views, offscreen, 4x MSAA."""
from __future__ import annotations

import moderngl
import numpy as np

from shared.render.camera import Camera, frame_bounds
from shared.gl.context import create_context
from shared.render.lighting import Light
from shared.plant.model import PlantModel
from shared.render.passes.geometry import GeometryPass
from shared.gl.target import OffscreenTarget

# Viewing directions (camera looks along these), Y up.
VIEWS = {
    "front": (0.0, 0.0, -1.0),
    "side": (-1.0, 0.0, 0.0),
    "top": (0.0, -1.0, 0.0),
    "three_quarter": (-0.6, -0.45, -0.66),
}


def view_camera(model: PlantModel, view: str | tuple, ortho: bool = False, fov: float = 30.0) -> Camera:
    direction = VIEWS[view] if isinstance(view, str) else view
    return frame_bounds(model.bounds(), direction, fov=fov, ortho=ortho)


def render_model(model: PlantModel, cameras: dict[str, Camera], size=(512, 512), light: Light | None = None,
                 ctx: moderngl.Context | None = None, background=(0.0, 0.0, 0.0, 0.0),
                 only: int | None = None) -> dict[str, np.ndarray]:
    """Render ``model`` from each camera; returns name -> (H, W, 4) uint8 (alpha = coverage)."""
    ctx = ctx or create_context(window=False)
    light = light or Light()
    passes = GeometryPass(ctx)
    gpu = passes.upload(model)
    out = {}
    with OffscreenTarget(ctx, size, samples=4) as target:
        for name, cam in cameras.items():
            target.use(clear=background)
            passes.draw(gpu, cam, light, aspect=size[0] / size[1], only=only)
            out[name] = target.read()
    passes.release_all()
    return out


def render_views(model: PlantModel, size: int = 512, views=tuple(VIEWS), ortho: bool = False,
                 light: Light | None = None, ctx: moderngl.Context | None = None,
                 only: int | None = None) -> dict[str, np.ndarray]:
    cams = {v: view_camera(model, v, ortho=ortho) for v in views}
    return render_model(model, cams, (size, size), light=light, ctx=ctx, only=only)


def composite(rgba: np.ndarray, background=(200, 215, 230)) -> np.ndarray:
    """(H, W, 3) uint8: the render over a flat background, for PNG previews."""
    a = rgba[..., 3:4].astype(np.float32) / 255.0
    bg = np.asarray(background, np.float32)
    return (rgba[..., :3] * a + bg * (1 - a)).astype(np.uint8)
