"""Draw terrain tiles: one height-field grid mesh per tile, one draw call each.

Where a world has a water level, ground below it is drawn as the lake's flat
surface (the vertex shader lifts it; the fragment shader shades water). Tiles
that lie wholly above it are drawn by a program without the water (``WATER``
undefined): llvmpipe would shade both the water and the ground of every fragment. For the
same reason a tile beyond the sun's shadow map, or under no far tile's canopy grid, is drawn by
a program without that lookup (``SHADOW_MAP`` / ``CANOPY_MAP`` 0, shaders/shadowmap.glsl).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import moderngl
import numpy as np

from shared.gl.shaders import load_program
from shared.gl.upload import set_uniforms
from shared.render.canopy import EXTINCTION
from shared.render.passes.shadow_map import CANOPY_UNIT
from shared.world.terrain import terrain_tile_mesh


@dataclass
class GpuTerrainTile:
    """GL resources of one terrain tile, owned by the :class:`TerrainPass`."""

    vbo: moderngl.Buffer
    ibo: moderngl.Buffer
    n_indices: int
    wet: bool                  # some of its ground lies below the water level: drawn by the water program
    bounds: np.ndarray         # (2, 3) box of its mesh
    vaos: dict = field(default_factory=dict)   # program key -> vertex array, made on first use

    @property
    def nbytes(self) -> int:
        return self.vbo.size + self.ibo.size


@dataclass
class GpuCanopy:
    """A far or horizon tile's leaf-area grid on the GPU, for the ground under it."""

    texture: moderngl.Texture
    uniforms: dict


class TerrainPass:
    """Meshes terrain tiles of a world and draws them; owns what it uploads."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.programs: dict[tuple, moderngl.Program] = {}   # (wet, shadowed, canopy) -> program
        self._frame: dict = {}
        self._fresh: set = set()       # programs given this frame's uniforms
        self._uploaded: list[GpuTerrainTile] = []
        self.water_level: float | None = None  # of the world last uploaded from

    def upload(self, world, level: int, x: int, z: int) -> GpuTerrainTile:
        """The mesh of pyramid tile (level, x, z); coarser grids for coarser (farther) tiles."""
        self.water_level = getattr(world, "water_level", None)
        pos, nrm, tris = terrain_tile_mesh(world, x, z, level=level, resolution=16 if level else 24)
        wet = self.water_level is not None and len(pos) > 0 and float(pos[:, 1].min()) < self.water_level
        vbo = self.ctx.buffer(np.hstack([pos, nrm]).astype("f4").tobytes())
        ibo = self.ctx.buffer(tris.astype("u4").tobytes())
        bounds = np.stack([pos.min(0), pos.max(0)]) if len(pos) else np.zeros((2, 3))
        if wet:   # the vertex shader lifts drowned ground to the water: the box holds the surface drawn
            bounds[1, 1] = max(bounds[1, 1], self.water_level)
        gpu = GpuTerrainTile(vbo, ibo, tris.size, wet, bounds)
        self._uploaded.append(gpu)
        return gpu

    def program(self, wet: bool, shadowed: bool, canopy: bool) -> moderngl.Program:
        """The terrain program with the water, the shadow map's lookup and the canopy grid's, each in or out."""
        key = (bool(wet), bool(shadowed), bool(canopy))
        prog = self.programs.get(key)
        if prog is None:
            defines = {"SHADOW_MAP": int(shadowed), "CANOPY_MAP": int(canopy), **({"WATER": 1} if wet else {})}
            prog = self.programs[key] = load_program(self.ctx, "terrain.vert", "terrain.frag", defines)
        return prog

    def begin(self, frame_uniforms: dict) -> None:
        """Set the view uniforms (:func:`shared.render.passes.view.view_uniforms`) for the tiles that follow."""
        # below the water level the ground is drawn as the lake's surface
        self._frame = {**frame_uniforms, "water_level": -1e9 if self.water_level is None else float(self.water_level)}
        self._fresh = set()

    def draw(self, gpu: GpuTerrainTile, canopy: GpuCanopy | None = None, shadowed: bool = True) -> int:
        """One draw call for the tile; ``canopy`` darkens the ground under a far or horizon tile;
        ``shadowed`` False: the tile lies beyond the shadow map's ring (its lookup is left out)."""
        key = (gpu.wet, bool(shadowed), canopy is not None)
        prog = self.program(*key)
        if key not in self._fresh:
            set_uniforms(prog, self._frame)
            self._fresh.add(key)
        if canopy is not None:
            canopy.texture.use(CANOPY_UNIT)
            set_uniforms(prog, canopy.uniforms)
        vao = gpu.vaos.get(key)
        if vao is None:
            vao = gpu.vaos[key] = self.ctx.vertex_array(prog, [(gpu.vbo, "3f 3f", "in_position", "in_normal")],
                                                        gpu.ibo, skip_errors=True)
        vao.render(moderngl.TRIANGLES, vertices=gpu.n_indices)
        return 1

    def upload_canopy(self, lai: np.ndarray, lo, size, height: float) -> GpuCanopy:
        """A (G, G) leaf area grid (rows along z) over the ground box lo (x, z) .. lo + size."""
        g = np.ascontiguousarray(lai, dtype="f4")
        tex = self.ctx.texture((g.shape[1], g.shape[0]), 1, g.tobytes(), dtype="f4")
        tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        tex.repeat_x = tex.repeat_y = False
        return GpuCanopy(tex, {"canopy_on": True, "canopy_map": CANOPY_UNIT,
                               "canopy_box": (float(lo[0]), float(lo[1]), 1.0 / float(size[0]), 1.0 / float(size[1])),
                               "canopy_params": (float(height), EXTINCTION)})

    def release_canopy(self, canopy: GpuCanopy) -> None:
        canopy.texture.release()

    def release(self, gpu: GpuTerrainTile) -> None:
        """Release one tile's GL objects."""
        for obj in (*gpu.vaos.values(), gpu.vbo, gpu.ibo):
            obj.release()
        gpu.vaos = {}
        if gpu in self._uploaded:
            self._uploaded.remove(gpu)

    def release_all(self) -> None:
        """Release every uploaded tile."""
        for gpu in list(self._uploaded):
            self.release(gpu)
