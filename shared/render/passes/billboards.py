"""Draw billboard clouds, lit from their normal textures, pre-lit, or colour only."""
from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from shared.render.camera import Camera
from shared.cloud.asset import LIGHTING_MODES, BillboardCloud
from shared.render.lighting import Light
from shared.gl.shaders import load_program
from shared.gl.upload import set_uniforms, upload_texture


@dataclass
class GpuCloud:
    vao: moderngl.VertexArray
    buffers: list
    textures: list
    n_indices: int
    materials: dict


def cloud_vertices(cloud: BillboardCloud) -> tuple[np.ndarray, np.ndarray]:
    """Interleaved (4N, 8) float32 position, normal, uv and (2N, 3) uint32 triangles."""
    n = cloud.n_billboards
    pos = cloud.corners.reshape(-1, 3)
    nrm = np.repeat(cloud.normals, 4, axis=0)
    uv = cloud.quad_uvs().reshape(-1, 2)
    tris = (np.array([[0, 1, 2], [0, 2, 3]])[None] + 4 * np.arange(n)[:, None, None]).reshape(-1, 3)
    return np.hstack([pos, nrm, uv]).astype("f4"), tris.astype("u4")


class BillboardPass:
    """Owns the GL resources of the clouds it uploads."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.prog = load_program(ctx, "billboard.vert", "billboard.frag")
        self._uploaded: list[GpuCloud] = []

    def upload(self, cloud: BillboardCloud) -> GpuCloud:
        verts, tris = cloud_vertices(cloud)
        vbo = self.ctx.buffer(verts.tobytes())
        ibo = self.ctx.buffer(tris.tobytes())
        vao = self.ctx.vertex_array(self.prog, [(vbo, "3f 3f 2f", "in_position", "in_normal", "in_texcoord_0")],
                                    ibo, skip_errors=True)
        texs = [upload_texture(self.ctx, cloud.color, repeat=False, alpha_cutoff=0.5, alpha_max=254),
                upload_texture(self.ctx, cloud.normal, repeat=False),
                upload_texture(self.ctx, cloud.prelit, repeat=False, alpha_cutoff=0.5, alpha_max=254)]
        gpu = GpuCloud(vao, [vbo, ibo], texs, tris.size, cloud.meta.get("materials", {}))
        self._uploaded.append(gpu)
        return gpu

    def draw(self, gpu: GpuCloud, camera: Camera, light: Light, aspect: float,
             model_matrix: np.ndarray | None = None, alpha_cutoff: float = 0.5, mode: str = "normal",
             fog: tuple | None = None, debug_color=(0.0, 0.0, 0.0, 0.0)) -> int:
        """Draw one cloud. ``fog`` is (colour, density per metre); programs are shared,
        so every draw sets all of its uniforms."""
        if mode not in LIGHTING_MODES:
            raise ValueError(f"lighting mode {mode!r} must be one of {LIGHTING_MODES}")
        m = np.eye(4) if model_matrix is None else np.asarray(model_matrix, np.float64)
        rot = m[:3, :3] / np.cbrt(abs(np.linalg.det(m[:3, :3])) or 1.0)
        leaf = gpu.materials.get("leaf", {"specular": 0.08, "shininess": 24.0, "translucency": 0.5})
        bark = gpu.materials.get("bark", {"specular": 0.15, "shininess": 12.0, "translucency": 0.0})
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        for i, t in enumerate(gpu.textures):
            t.use(i)
        set_uniforms(self.prog, {
            "m_proj": camera.projection(aspect), "m_view": camera.view(), "m_model": m,
            "camera_pos": camera.position, "view_forward": camera.forward, "ortho": camera.is_ortho,
            "texture0": 0, "texture1": 1, "texture2": 2,
            "lighting_mode": LIGHTING_MODES.index(mode), "alpha_cutoff": float(alpha_cutoff),
            "leaf_material": (leaf["specular"], leaf["shininess"], leaf["translucency"]),
            "bark_material": (bark["specular"], bark["shininess"], 0.0),
            "fog_color": fog[0] if fog else (0.0, 0.0, 0.0), "fog_density": float(fog[1]) if fog else 0.0,
            "fog_origin": camera.position, "debug_color": tuple(debug_color),
            **light.uniforms(),
        })
        if "m_model_normal" in self.prog:
            self.prog["m_model_normal"].write(np.ascontiguousarray(rot.T, dtype="f4").tobytes())
        gpu.vao.render(moderngl.TRIANGLES, vertices=gpu.n_indices)
        return 1

    def release(self, gpu: GpuCloud) -> None:
        gpu.vao.release()
        for obj in gpu.buffers + gpu.textures:
            obj.release()
        if gpu in self._uploaded:
            self._uploaded.remove(gpu)

    def release_all(self) -> None:
        for gpu in list(self._uploaded):
            self.release(gpu)
