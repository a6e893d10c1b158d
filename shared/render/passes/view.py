"""The per-frame uniforms every pass sets: camera, light, fog and the LOD debug colour.

Programs are cached per context and shared between passes, so each pass sets
all of these on every draw instead of trusting what another pass left behind.
"""
from __future__ import annotations

import numpy as np

from shared.render.camera import Camera
from shared.render.lighting import Light
from shared.render.passes.shadow_map import CANOPY_UNIT, SHADOW_UNIT

NO_DEBUG = (0.0, 0.0, 0.0, 0.0)


def view_uniforms(camera: Camera, light: Light, aspect: float, fog: tuple | None = None,
                  debug_color=NO_DEBUG, model_matrix: np.ndarray | None = None) -> dict:
    """Uniforms of one view. ``fog`` is (colour (3,), density per metre) or None for no fog."""
    return {"m_proj": camera.projection(aspect), "m_view": camera.view(),
            "m_model": np.eye(4) if model_matrix is None else np.asarray(model_matrix, np.float64),
            "camera_pos": camera.position, "view_forward": camera.forward, "ortho": camera.is_ortho,
            "fog_color": tuple(fog[0]) if fog else (0.0, 0.0, 0.0), "fog_density": float(fog[1]) if fog else 0.0,
            "fog_origin": camera.position, "debug_color": tuple(debug_color), **light.uniforms(),
            # no sun shadow map unless the renderer adds one; its sampler never shares unit 0 with texture0
            "shadow_on": False, "shadow_map": SHADOW_UNIT, "canopy_on": False, "canopy_map": CANOPY_UNIT}
