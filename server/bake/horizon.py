"""Horizon tiles: a tile's plants baked into a few vertical slices.

In the spirit of the volumetric textures the paper uses for the background:
``k`` parallel slices across x and ``k`` across z, each textured with what the
tile's merged far geometry shows inside its slab (colour, normal, and the
plants' baked visibility turned into the world's frame). Every
horizon tile gets the same number of texels whatever its level, so texel
density halves with each pyramid level while the tile's side doubles, and the
cost of a ring of horizon tiles stays bounded however far the view reaches.

The result is a :class:`BillboardCloud`, drawn by the billboard pass.
"""
from __future__ import annotations

import moderngl
import numpy as np

from shared.cloud.asset import BillboardCloud
from shared.cloud.dither import dither_alpha
from shared.gl.upload import set_uniforms
from shared.render.camera import look_at, orthographic
from shared.render.passes.far_tiles import FarTilePass
from shared.world.far_tile import FarTile

from .atlas import dilate_rgba, layout, nearest_flat, smooth_normals
from .gl_objects import GLObjects

PADDING = 2  # texels around each slice's rectangle in the atlas


def slice_quads(bounds: np.ndarray, k: int) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """(corners (4, 3), normal (3,), half thickness) of 2k vertical slices of a (2, 3) box."""
    lo, hi = np.asarray(bounds, np.float64)
    out = []
    for axis in (0, 2):
        other = 2 - axis
        width = (hi[axis] - lo[axis]) / k
        for i in range(k):
            c = lo[axis] + (i + 0.5) * width
            u = np.zeros(3)
            u[other] = 1.0 if axis == 0 else -1.0
            v = np.array([0.0, 1.0, 0.0])
            n = np.cross(u, v)
            centre = 0.5 * (lo + hi)
            centre[axis] = c
            hu = 0.5 * (hi[other] - lo[other])
            hv = 0.5 * (hi[1] - lo[1])
            corners = np.stack([centre - hu * u - hv * v, centre + hu * u - hv * v,
                                centre + hu * u + hv * v, centre - hu * u + hv * v])
            out.append((corners, n, 0.5 * width))
    return out


def bake_horizon_tile(ctx: moderngl.Context, far_pass: FarTilePass, tile: FarTile, level: int,
                      k: int = 3, texels: int = 256, normal_sigma: float = 0.0) -> BillboardCloud:
    """Bake ``tile`` (merged far geometry) into 2k slices; ``texels`` per slice side; the
    normals averaged over ``normal_sigma`` texels (:func:`smooth_normals`; 0: the leaves' own)."""
    if k < 1 or texels < 8:
        raise ValueError(f"need k >= 1 (got {k}) and texels >= 8 (got {texels})")
    quads = slice_quads(tile.bounds, k)
    ext = np.array([[np.linalg.norm(c[1] - c[0]), np.linalg.norm(c[3] - c[0])] for c, _, _ in quads])
    atlas = 1 << int(np.ceil(np.log2(texels * np.sqrt(len(quads) * 1.3))))
    rects, density = layout(ext, atlas_size=atlas, padding=PADDING)
    with GLObjects() as gl, far_pass.baking(tile) as (prog, draw):
        atts = [gl.own(ctx.texture((atlas, atlas), 4)) for _ in range(3)]
        depth = gl.own(ctx.depth_renderbuffer((atlas, atlas)))
        fbo = gl.own(ctx.framebuffer(atts, depth))
        fbo.use()
        fbo.clear(0, 0, 0, 0, depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)
        for (corners, n, half), (x, y, w, h) in zip(quads, rects):
            centre = corners.mean(0)
            u = corners[1] - corners[0]
            v = corners[3] - corners[0]
            reach = half
            # Near and far planes are the slab's faces: only the slab's plants land in its texture.
            view = look_at(centre + n * reach, centre, up=v / np.linalg.norm(v))
            set_uniforms(prog, {"m_proj": orthographic(np.linalg.norm(u) / 2, np.linalg.norm(v) / 2, 0.0, 2 * reach),
                                "m_view": view, "slice_normal": n, "camera_pos": centre + n * 1e4})
            ctx.viewport = (int(x), int(y), int(w), int(h))
            draw()
        imgs = [np.frombuffer(a.read(alignment=1), np.uint8).reshape(atlas, atlas, 4)[::-1].copy() for a in atts]
    color, normal, visibility = imgs
    mask = color[..., 3] > 0
    near = nearest_flat(mask)
    alpha = dither_alpha(mask)
    color = dilate_rgba(color, near, alpha)
    normal = dilate_rgba(smooth_normals(normal, mask, normal_sigma, reach=PADDING), near)
    visibility = dilate_rgba(visibility, near, alpha)
    x, y, w, h = rects.T.astype(np.float64)
    uv = np.stack([x / atlas, y / atlas, (x + w) / atlas, (y + h) / atlas], 1)
    return BillboardCloud(
        corners=np.array([q[0] for q in quads]), normals=np.array([q[1] for q in quads]),
        clusters=np.arange(len(quads)), rects=uv, color=color, normal=normal, visibility=visibility,
        # no pre-lit variant: the horizon is drawn normal-mapped or colour-only
        prelit=np.zeros((1, 1, 4), np.uint8),
        meta={"kind": "horizon", "level": int(level), "slices": 2 * k, "texels": texels,
              "texels_per_metre": density, "n_plants": tile.n_plants, "layers": tile.layers})


def empty_horizon(level: int, tile: FarTile) -> BillboardCloud:
    """The horizon tile of a tile without plants: no slices, a tiny transparent atlas."""
    blank = np.zeros((4, 4, 4), np.uint8)
    return BillboardCloud(corners=np.zeros((0, 4, 3)), normals=np.zeros((0, 3)), clusters=np.zeros(0),
                          rects=np.zeros((0, 4)), color=blank, normal=blank, prelit=np.zeros((1, 1, 4), np.uint8),
                          meta={"kind": "horizon", "level": int(level), "slices": 0, "n_plants": 0,
                                "layers": tile.layers})
