"""Draw merged far tiles: one draw call per tile, species atlases in a texture array."""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass

import moderngl
import numpy as np

from shared.cloud.asset import BillboardCloud
from shared.gl.shaders import load_program
from shared.gl.upload import default_anisotropy, set_uniforms
from shared.render.camera import Camera
from shared.render.lighting import Light
from shared.render.materials import cloud_material_uniforms
from shared.render.passes.view import NO_DEBUG, view_uniforms
from shared.render.visibility import NEUTRAL
from shared.world.far_tile import VERTEX_FORMAT, FarTile


@dataclass
class GpuFarTile:
    """GL resources of one merged far tile; ``bounds`` (2, 3) its box."""

    vao: moderngl.VertexArray
    vbo: moderngl.Buffer
    ibo: moderngl.Buffer
    n_indices: int
    bounds: np.ndarray


def _atlas(cloud: BillboardCloud, key: str) -> np.ndarray:
    """One of a cloud's atlases at full size; a cloud without visibility sees everything."""
    if key == "visibility" and not cloud.has_visibility:
        return np.broadcast_to(np.uint8((*NEUTRAL, 255)), cloud.color.shape)
    return getattr(cloud, key)


class FarTilePass:
    """Owns the species texture arrays and the uploaded tiles."""

    def __init__(self, ctx: moderngl.Context, clouds: list[BillboardCloud]):
        if not clouds:
            raise ValueError("a far-tile pass needs at least one species cloud")
        sizes = {c.atlas_size for c in clouds}
        if len(sizes) != 1:
            raise ValueError(f"species clouds for far tiles must share one atlas size, got {sorted(sizes)}")
        self.ctx = ctx
        self.prog = load_program(ctx, "far_tile.vert", "far_tile.frag")
        w, h = sizes.pop()
        self.layers = [c.id for c in clouds]
        self.textures = []
        for key in ("color", "normal", "visibility"):
            # Array layers from image rows (top first) to GL rows (bottom first), like 2D textures.
            data = np.stack([_atlas(c, key)[::-1] for c in clouds])
            tex = ctx.texture_array((w, h, len(clouds)), 4, np.ascontiguousarray(data).tobytes())
            tex.repeat_x = tex.repeat_y = False
            tex.build_mipmaps()
            if key == "visibility":  # smooth across texels: the nearest mip level, not two (4 ns, not 13)
                tex.filter = (moderngl.LINEAR_MIPMAP_NEAREST, moderngl.LINEAR)
            else:
                tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
                tex.anisotropy = default_anisotropy(ctx)
            self.textures.append(tex)
        self.materials = cloud_material_uniforms(clouds[0].meta.get("materials"))
        self._tiles: list[GpuFarTile] = []
        self._cutoff = 0.5

    def upload(self, tile: FarTile) -> GpuFarTile:
        """One tile's merged quads (its layers must be this pass's species clouds)."""
        if tile.layers != self.layers:
            raise ValueError("tile was merged against a different species set")
        vbo = self.ctx.buffer(tile.vertices.tobytes())
        ibo = self.ctx.buffer(tile.indices.astype("u4").tobytes())
        vao = self.ctx.vertex_array(self.prog, [(vbo, VERTEX_FORMAT, "in_position", "in_texcoord_0", "in_normal",
                                                 "in_layer", "in_rotation")], ibo, skip_errors=True)
        gpu = GpuFarTile(vao, vbo, ibo, len(tile.indices), tile.bounds.astype(np.float64))
        self._tiles.append(gpu)
        return gpu

    def begin(self, camera: Camera, light: Light, aspect: float, mode: str = "normal",
              alpha_cutoff: float = 0.5, fog: tuple | None = None, debug_color=NO_DEBUG) -> None:
        """Per-frame state shared by every tile drawn after it; ``fog`` is (colour, density)."""
        self._cutoff = float(alpha_cutoff)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        for i, t in enumerate(self.textures):
            t.use(i)
        set_uniforms(self.prog, {
            **view_uniforms(camera, light, aspect, fog, debug_color), **self.materials,
            "texture0": 0, "texture1": 1, "texture2": 2, "alpha_cutoff": float(alpha_cutoff),
            "lighting_mode": 0 if mode == "normal" else 2,
        })

    def draw(self, gpu: GpuFarTile, alpha_cutoff: float | None = None) -> int:
        """One draw call for the whole tile; ``alpha_cutoff`` overrides :meth:`begin`'s (crossfade)."""
        lo, hi = gpu.bounds
        cutoff = self._cutoff if alpha_cutoff is None else float(alpha_cutoff)
        set_uniforms(self.prog, {"tile_min": lo, "tile_size": hi - lo, "alpha_cutoff": cutoff})
        gpu.vao.render(moderngl.TRIANGLES, vertices=gpu.n_indices)
        return 1

    @contextmanager
    def baking(self, tile: FarTile):
        """``tile`` uploaded for a bake and the species arrays bound: yields (the ``BAKE`` program, a
        callable that draws the tile). The program writes albedo, world normal and visibility to
        three targets (horizon slices, canopy surfaces); the caller sets its view and projection
        (and ``slice_normal``, ``camera_pos``); the tile is released afterwards."""
        prog = load_program(self.ctx, "far_tile.vert", "far_tile.frag", {"BAKE": 1})
        gpu = self.upload(tile)
        vao = self.ctx.vertex_array(prog, [(gpu.vbo, VERTEX_FORMAT, "in_position", "in_texcoord_0", "in_normal",
                                            "in_layer", "in_rotation")], gpu.ibo, skip_errors=True)
        try:
            for i, t in enumerate(self.textures):
                t.use(i)
            lo, hi = gpu.bounds
            set_uniforms(prog, {"texture0": 0, "texture1": 1, "texture2": 2, "alpha_cutoff": 0.5,
                                "tile_min": lo, "tile_size": hi - lo})
            yield prog, lambda: vao.render(moderngl.TRIANGLES, vertices=gpu.n_indices)
        finally:
            vao.release()
            self.release(gpu)

    def release(self, gpu: GpuFarTile) -> None:
        """Release one uploaded tile."""
        for obj in (gpu.vao, gpu.vbo, gpu.ibo):
            obj.release()
        if gpu in self._tiles:
            self._tiles.remove(gpu)

    def release_all(self) -> None:
        """Release every tile and the species texture arrays."""
        for gpu in list(self._tiles):
            self.release(gpu)
        for t in self.textures:
            t.release()
        self.textures = []
