"""Bake and draw canopy surfaces (shared/render/surface.py): a tile's crowns from above.

A bake draws the tile's plants, merged as a far tile, top-down and orthographic into
colour, normal and visibility textures with a depth buffer (the horizon slices'
program, ``BAKE``); the depth becomes the height field's mesh, the textures stay on
the GPU as the surface's. Colours are stored premultiplied by coverage (cleared to
zero), so their mipmaps and bilinear edges keep the crowns' colour instead of
darkening toward the empty texels; the shader divides it back out.
"""
from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from shared.gl.shaders import load_program
from shared.gl.upload import default_anisotropy, set_uniforms
from shared.render.camera import look_at, orthographic
from shared.render.lighting import Light
from shared.render.passes.far_tiles import FarTilePass
from shared.render.surface import (CELLS, bake_box, depth_heights, front_to_back_orders, height_normals,
                                   order_for, sky_openness, sun_openness, surface_mesh)

from shared.world.far_tile import FarTile

RELIEF_TEXELS = 128   # the relief's resolution: 0.4 to 0.5 m for a 50 m tile, crowns 3 to 8 m across
SUN_TOLERANCE = 0.9998  # cos of the sun's move (about 1 degree) after which a surface's relief is redone


@dataclass
class GpuSurface:
    """GL resources of one canopy surface; ``bounds`` (2, 3) its box, ``top`` the height its crowns'
    tops reach over most of it (their 90th percentile: one tall tree does not hold the tile back)."""

    vao: moderngl.VertexArray
    vbo: moderngl.Buffer
    ibo: moderngl.Buffer
    textures: list
    n_indices: int
    bounds: np.ndarray
    top: float
    relief: moderngl.Texture = None   # sky openness, sun openness, height-field normal x, z (surface.py)
    heights: np.ndarray = None        # (R, R) the relief's heights, for a new sun
    texel: float = 1.0                # metres a relief texel
    sun: tuple = (0.0, 1.0, 0.0)      # the sun direction the relief's sun channel was made for
    relief_data: np.ndarray = None    # (R, R, 4) uint8: the relief as uploaded (a new sun redoes channel 1)
    vao_color: moderngl.VertexArray = None  # the colour-only program's, made on its first draw

    @property
    def nbytes(self) -> int:
        return self.vbo.size + self.ibo.size + sum(t.width * t.height * 4 * 4 // 3 for t in self.textures + [self.relief])


class SurfacePass:
    """Owns the uploaded surfaces and the program that draws them.

    Besides the top-down bake, each surface carries its relief: how much of the sky and the
    sun each point of the height field sees past its neighbours, and the field's own normal.
    The bake's visibility is each plant's of itself; the relief adds what plants do to each
    other (the dark gaps between crowns, the shaded side of a crown away from the sun), which
    from across the canopy is most of what the eye sees.
    """

    def __init__(self, ctx: moderngl.Context, cells: int = CELLS):
        self.ctx = ctx
        self.cells = cells
        self.sun = tuple(Light().sun_dir)   # the light the next bakes' relief is made for (the renderer's last)
        self._surfaces: list[GpuSurface] = []

    def program(self, mode: str):
        """The surface program of a lighting mode (``color``: the up normal, no normal texture)."""
        return load_program(self.ctx, "surface.vert", "surface.frag", {"LIGHTING": 2 if mode == "color" else 0})

    def bake(self, far_pass: FarTilePass, tile: FarTile, texels: int) -> GpuSurface | None:
        """Bake ``tile`` (merged against ``far_pass``'s species) into a surface; None if it is empty."""
        if not len(tile.indices):
            return None
        ctx = self.ctx
        lo_xz, side = bake_box(tile.bounds)
        bottom = float(tile.bounds[0][1]) - 0.5
        top = float(tile.bounds[1][1]) + 0.5
        centre = np.array([lo_xz[0] + side / 2, top, lo_xz[1] + side / 2])
        atts = [ctx.texture((texels, texels), 4) for _ in range(3)]
        depth = ctx.depth_texture((texels, texels))
        fbo = ctx.framebuffer(atts, depth)
        try:
            with far_pass.baking(tile) as (prog, draw):
                fbo.use()
                ctx.viewport = (0, 0, texels, texels)
                fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
                ctx.enable(moderngl.DEPTH_TEST)
                ctx.depth_func = "<"
                ctx.disable(moderngl.CULL_FACE)
                # row 0 of the image (GL's bottom) at the box's largest z: up on screen is -z
                set_uniforms(prog, {"slice_normal": (0.0, 1.0, 0.0), "camera_pos": centre + [0.0, 1e4, 0.0],
                                    "m_view": look_at(centre, centre - [0.0, 1.0, 0.0], up=(0.0, 0.0, -1.0)),
                                    "m_proj": orthographic(side / 2, side / 2, 0.0, top - bottom)})
                draw()
                d = np.frombuffer(depth.read(), np.float32).reshape(texels, texels)
        finally:
            # callers bind their own target before they draw; the window's is the screen
            if ctx.screen is not None:
                ctx.screen.use()
            for obj in (fbo, depth):
                obj.release()
        heights, covered = depth_heights(d, top, bottom)
        if not covered.any():
            for t in atts:
                t.release()
            return None
        verts, tris = surface_mesh(heights, covered, lo_xz, side, floor=bottom, cells=self.cells)
        for i, t in enumerate(atts):
            t.repeat_x = t.repeat_y = False
            t.build_mipmaps()
            # colour trilinear; normal and visibility the nearest mip level, not two (4 ns a fetch, not 13)
            t.filter = (moderngl.LINEAR_MIPMAP_LINEAR if i == 0 else moderngl.LINEAR_MIPMAP_NEAREST, moderngl.LINEAR)
            t.anisotropy = default_anisotropy(ctx)  # seen at grazing angles: blur along one axis only
        vbo = ctx.buffer(verts.tobytes())
        ibo = ctx.buffer(front_to_back_orders(tris, self.cells).tobytes())   # 8 orders, one after the other
        vao = ctx.vertex_array(self.program("normal"), [(vbo, "3f 2f", "in_position", "in_texcoord_0")], ibo)
        box = np.array([[lo_xz[0], bottom, lo_xz[1]], [lo_xz[0] + side, float(heights[covered].max()), lo_xz[1] + side]])
        k = max(1, texels // RELIEF_TEXELS)
        coarse = heights.reshape(texels // k, k, texels // k, k).max(axis=(1, 3))
        relief = ctx.texture(coarse.shape[::-1], 4)
        relief.repeat_x = relief.repeat_y = False
        relief.filter = (moderngl.LINEAR_MIPMAP_NEAREST, moderngl.LINEAR)
        s = GpuSurface(vao, vbo, ibo, atts, tris.size, box, float(np.percentile(heights[covered], 90)),
                       relief, coarse, side / coarse.shape[0], self.sun)
        self._write_relief(s, sky=True)
        self._surfaces.append(s)
        return s

    def _write_relief(self, s: GpuSurface, sky: bool = False) -> None:
        if sky:
            n = height_normals(s.heights, s.texel)
            s.relief_data = np.empty(s.heights.shape + (4,), np.uint8)
            s.relief_data[..., 0] = np.round(255 * sky_openness(s.heights, s.texel))
            s.relief_data[..., 2] = np.round(127.5 + 127.5 * n[..., 0])
            s.relief_data[..., 3] = np.round(127.5 + 127.5 * n[..., 2])
        data = s.relief_data
        data[..., 1] = np.round(255 * sun_openness(s.heights, s.texel, s.sun))
        s.relief.write(data.tobytes())
        s.relief.build_mipmaps()

    def follow_sun(self, sun_dir, limit: int = 8) -> int:
        """Redo the sun channel of up to ``limit`` surfaces made for another sun; returns how many.

        Bounded per call so that a moving sun costs a few milliseconds a frame, not a hitch."""
        sun = tuple(float(v) for v in np.asarray(sun_dir, np.float64) / np.linalg.norm(sun_dir))
        self.sun = sun
        done = 0
        for s in self._surfaces:
            if done >= limit:
                break
            if float(np.dot(s.sun, sun)) < SUN_TOLERANCE:
                s.sun = sun
                self._write_relief(s)
                done += 1
        return done

    def begin(self, common: dict, materials: dict, mode: str) -> None:
        """Per-frame state of every surface drawn after it: ``common`` the view's uniforms."""
        prog = self.program(mode)
        set_uniforms(prog, {**common, **materials, "texture0": 0, "texture1": 1, "texture2": 2, "texture3": 3})
        self.ctx.enable(moderngl.DEPTH_TEST)
        self._mode = mode

    def draw(self, gpu: GpuSurface, share: float, eye) -> int:
        """One draw call, its cells front to back from ``eye`` (3,); ``share`` in (0, 1] the surface's
        part of its crossfade with the plants."""
        lo, hi = gpu.bounds
        first = order_for(eye, (lo[0], lo[2]), float(hi[0] - lo[0])) * gpu.n_indices
        prog = self.program(self._mode)
        set_uniforms(prog, {"share": float(share)})
        for i, t in enumerate(gpu.textures + [gpu.relief]):
            t.use(i)
        if self._mode == "color" and gpu.vao_color is None:  # another program than the first vertex array's
            gpu.vao_color = self.ctx.vertex_array(prog, [(gpu.vbo, "3f 2f", "in_position", "in_texcoord_0")], gpu.ibo)
        vao = gpu.vao_color if self._mode == "color" else gpu.vao
        vao.render(moderngl.TRIANGLES, vertices=gpu.n_indices, first=first)
        return 1

    def release(self, gpu: GpuSurface) -> None:
        """Release one surface."""
        for obj in (gpu.vao, gpu.vao_color, gpu.vbo, gpu.ibo, *gpu.textures, gpu.relief):
            if obj is not None:
                obj.release()
        if gpu in self._surfaces:
            self._surfaces.remove(gpu)

    def release_all(self) -> None:
        for gpu in list(self._surfaces):
            self.release(gpu)
