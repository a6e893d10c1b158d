"""Draw plant models as lit geometry: one model with a model matrix, or many instances.

The single-model form is the reference the billboards are judged by (the
evaluator, the gallery, the reference renderer); the instanced form draws every
plant of a species in one call per material, each with its position, scale, yaw
and crossfade keep fraction (leaves past it are dropped in the vertex shader).
"""
from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from shared.gl.shaders import load_program
from shared.gl.upload import set_uniforms
from shared.plant.model import PlantModel
from shared.render.camera import Camera
from shared.render.crossfade import fade_ranks
from shared.render.lighting import Light
from shared.render.materials import plant_material_uniforms, upload_material_texture
from shared.render.passes.instances import INSTANCE_LAYOUT, InstanceBuffer
from shared.render.passes.view import NO_DEBUG, view_uniforms
from shared.render.visibility import NEUTRAL, vertex_visibility


@dataclass
class GpuPlant:
    """GL resources of one uploaded model, owned by the :class:`GeometryPass`.

    ``parts``: (vao, ibo, texture, material, n_indices) per material that has triangles;
    ``instances``: the per-plant buffer of the instanced form, else None.
    """

    vbo: moderngl.Buffer
    parts: list
    n_triangles: int
    instances: InstanceBuffer | None = None


class GeometryPass:
    """Draws :class:`PlantModel` objects; owns and releases everything it uploads."""

    def __init__(self, ctx: moderngl.Context, instanced: bool = False, visibility: bool = True):
        """``visibility``: bake each model's per-vertex visibility at upload (a render of the
        plant per direction of :mod:`shared.render.visibility`), else it sees everything."""
        self.ctx = ctx
        self.instanced = bool(instanced)
        self.visibility = bool(visibility)
        self.prog = load_program(ctx, "plant.vert", "plant.frag", {"INSTANCED": 1} if instanced else None)
        self._uploaded: list[GpuPlant] = []

    def upload(self, model: PlantModel) -> GpuPlant:
        """Vertices (with their visibility), per-material index buffers and textures of ``model``
        (and an instance buffer)."""
        vis = (vertex_visibility(self.ctx, model) if self.visibility
               else np.tile(np.float32(NEUTRAL) / 255.0, (len(model.positions), 1)))
        columns = [model.positions, model.normals, model.uvs, vis]
        layout, names = "3f 3f 2f 3f", ["in_position", "in_normal", "in_texcoord_0", "in_visibility"]
        if self.instanced:  # the crossfade drops leaves in this order
            columns.append(fade_ranks(model)[:, None])
            layout, names = layout + " 1f", names + ["in_rank"]
        vbo = self.ctx.buffer(np.hstack(columns).astype("f4").tobytes())
        inst = InstanceBuffer(self.ctx) if self.instanced else None
        parts = []
        for mi, mat in enumerate(model.materials):
            tris = model.triangles[model.material == mi]
            if len(tris) == 0:
                continue
            ibo = self.ctx.buffer(tris.astype("u4").tobytes())
            bindings = [(vbo, layout, *names)]
            if inst is not None:
                bindings.append((inst.buffer, INSTANCE_LAYOUT, "in_instance", "in_yaw_keep"))
            vao = self.ctx.vertex_array(self.prog, bindings, ibo, skip_errors=True)
            parts.append((vao, ibo, upload_material_texture(self.ctx, mat), mat, tris.size))
        gpu = GpuPlant(vbo, parts, model.n_triangles, inst)
        self._uploaded.append(gpu)
        return gpu

    def draw(self, gpu: GpuPlant, camera: Camera, light: Light, aspect: float,
             model_matrix: np.ndarray | None = None, alpha_cutoff: float = 0.5, only: int | None = None,
             sun_map: tuple | None = None) -> int:
        """Draw one uploaded model; returns the number of draw calls issued.

        ``only`` restricts the draw to one material kind (BARK or LEAF). ``sun_map``:
        (depth texture, (4, 4) world -> clip matrix) of the plant seen from the sun
        (:meth:`shared.render.visibility.Occluder.depth_map`), which then gives the sun's
        visibility instead of the baked per-vertex estimate: the lit reference.
        """
        if self.instanced:
            raise ValueError("an instanced GeometryPass draws with draw_instances()")
        uniforms = view_uniforms(camera, light, aspect, model_matrix=model_matrix)
        if sun_map is not None:
            sun_map[0].use(1)
            uniforms.update(sun_map=1, m_sun_map=np.asarray(sun_map[1], np.float64))
        self._begin({**uniforms, "has_sun_map": sun_map is not None})
        return self._render(gpu, alpha_cutoff, only, None)

    def draw_instances(self, gpu: GpuPlant, instances: np.ndarray, frame_uniforms: dict,
                       debug_color=NO_DEBUG, band_color=(0.0, 0.0, 0.0)) -> int:
        """Draw ``instances`` (N, 7) float32 rows (x, y, z, scale, cos yaw, sin yaw, keep) of one model.

        ``frame_uniforms`` as :func:`view_uniforms` makes them; returns the draw calls issued.
        """
        if gpu.instances is None:
            raise ValueError("this plant was uploaded by a GeometryPass without instancing")
        n = gpu.instances.fill(instances)
        if n == 0:
            return 0
        self._begin({**frame_uniforms, "debug_color": tuple(debug_color), "debug_band_color": tuple(band_color)})
        return self._render(gpu, 0.5, None, n)

    def _begin(self, uniforms: dict) -> None:
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        set_uniforms(self.prog, {**uniforms, "texture0": 0})

    def _render(self, gpu: GpuPlant, alpha_cutoff: float, only: int | None, instances: int | None) -> int:
        calls = 0
        for vao, _, tex, mat, n in gpu.parts:
            if only is not None and mat.kind != only:
                continue
            tex.use(0)
            set_uniforms(self.prog, plant_material_uniforms(mat, alpha_cutoff))
            if instances is None:
                vao.render(moderngl.TRIANGLES, vertices=n)
            else:
                vao.render(moderngl.TRIANGLES, vertices=n, instances=instances)
            calls += 1
        return calls

    def release(self, gpu: GpuPlant) -> None:
        """Release one uploaded model's GL objects."""
        for vao, ibo, tex, _, _ in gpu.parts:
            vao.release()
            ibo.release()
            tex.release()
        gpu.vbo.release()
        if gpu.instances is not None:
            gpu.instances.release()
        gpu.parts = []
        if gpu in self._uploaded:
            self._uploaded.remove(gpu)

    def release_all(self) -> None:
        """Release everything this pass uploaded."""
        for gpu in list(self._uploaded):
            self.release(gpu)
