"""Draw plant models as lit geometry (the reference the billboards are judged by)."""
from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from shared.render.camera import Camera
from shared.render.lighting import Light
from shared.plant.model import PlantModel
from shared.gl.shaders import load_program
from shared.gl.upload import set_uniforms, upload_texture


@dataclass
class GpuPlant:
    """GL resources of one uploaded model, owned by the :class:`GeometryPass`."""

    vbo: moderngl.Buffer
    parts: list  # (vao, ibo, texture, material, n_indices)


class GeometryPass:
    """Draws :class:`PlantModel` objects; owns and releases everything it uploads."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.prog = load_program(ctx, "plant.vert", "plant.frag")
        self._uploaded: list[GpuPlant] = []

    def upload(self, model: PlantModel) -> GpuPlant:
        inter = np.hstack([model.positions, model.normals, model.uvs]).astype("f4")
        vbo = self.ctx.buffer(inter.tobytes())
        parts = []
        for mi, mat in enumerate(model.materials):
            tris = model.triangles[model.material == mi]
            if len(tris) == 0:
                continue
            ibo = self.ctx.buffer(tris.astype("u4").tobytes())
            vao = self.ctx.vertex_array(
                self.prog, [(vbo, "3f 3f 2f", "in_position", "in_normal", "in_texcoord_0")], ibo,
                skip_errors=True)
            tex = upload_texture(self.ctx, mat.texture, repeat=not mat.is_leaf,
                                 alpha_cutoff=0.5 if mat.is_leaf else None)
            parts.append((vao, ibo, tex, mat, tris.size))
        gpu = GpuPlant(vbo, parts)
        self._uploaded.append(gpu)
        return gpu

    def draw(self, gpu: GpuPlant, camera: Camera, light: Light, aspect: float,
             model_matrix: np.ndarray | None = None, alpha_cutoff: float = 0.5, only: int | None = None) -> int:
        """Draw one uploaded model; returns the number of draw calls issued.

        ``only`` restricts the draw to one material kind (BARK or LEAF).
        """
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        set_uniforms(self.prog, {
            "m_proj": camera.projection(aspect),
            "m_view": camera.view(),
            "m_model": np.eye(4) if model_matrix is None else model_matrix,
            "camera_pos": camera.position,
            "view_forward": camera.forward,
            "ortho": camera.is_ortho,
            # programs are shared between passes: reset what other users may have set
            "fog_density": 0.0, "debug_color": (0.0, 0.0, 0.0, 0.0),
            **light.uniforms(),
        })
        calls = 0
        for vao, _, tex, mat, n in gpu.parts:
            if only is not None and mat.kind != only:
                continue
            calls += 1
            tex.use(0)
            set_uniforms(self.prog, {
                "texture0": 0,
                "alpha_cutoff": alpha_cutoff if mat.is_leaf else 0.0,
                "specular": mat.specular,
                "shininess": mat.shininess,
                "translucency": mat.translucency,
                "two_sided": mat.is_leaf,
            })
            vao.render(moderngl.TRIANGLES, vertices=n)
        return calls

    def release(self, gpu: GpuPlant) -> None:
        for vao, ibo, tex, _, _ in gpu.parts:
            vao.release()
            ibo.release()
            tex.release()
        gpu.vbo.release()
        gpu.parts = []
        if gpu in self._uploaded:
            self._uploaded.remove(gpu)

    def release_all(self) -> None:
        for gpu in list(self._uploaded):
            self.release(gpu)
