"""How much of the sky and of the sun a point of a plant sees past the plant's own leaves.

The plant's depth is rendered from ``N_DIRECTIONS`` directions spread over the
upper hemisphere (one tile each of one depth texture); a point's visibility
from direction ``d`` is its shadow test in that tile. The samples are fitted,
by least squares, with ``v(d) = a + bx dx + bz dz`` (``d`` toward the light,
in the plant's frame):

* ``a`` is the mean visibility over the sky's hemisphere: the ambient
  (sky) occlusion;
* ``a + bx dx + bz dz``, clamped to [0, 1], is the sun's visibility from any
  direction: the gradient says which side of the crown a point is on, which
  is what makes the sunlit side of a crown bright and the far side dark.

Three numbers fit the three free channels of an RGBA8 atlas (alpha is the
colour's coverage): ``(a, 0.5 + 0.5 bx, 0.5 + 0.5 bz)``; ``sun_visibility()``
in ``shaders/lighting.glsl`` decodes them. The sun's elevation is left out of
the fit (a fourth number): over the elevations a sun takes, the side the light
comes from matters more than its height, and the sky term already darkens
the crown's underside.

Everything that bakes visibility uses this one module: the cloud baker (per
texel), the geometry pass (per vertex, at upload) and the far tiles (through
their species' clouds).
"""
from __future__ import annotations

import moderngl
import numpy as np

from shared.gl.shaders import load_program
from shared.gl.upload import set_uniforms
from shared.plant.model import PlantModel
from shared.render.camera import look_at, orthographic
from shared.render.materials import upload_material_texture

N_DIRECTIONS = 16    # each costs a render of the plant; the fit needs a few per axis
TILE_SIZE = 256      # depth texels per direction: soft occlusion needs no more
BIAS_TEXELS = 2.5    # a leaf does not occlude itself within this depth
NEUTRAL = (255, 128, 128)  # encoded "sees everything": a = 1, no gradient


def visibility_directions(n: int = N_DIRECTIONS) -> np.ndarray:
    """(n, 3) unit directions toward the light: a Fibonacci spiral over the upper hemisphere."""
    if n < 3:
        raise ValueError(f"n {n!r} must be >= 3 (three numbers are fitted)")
    i = np.arange(n) + 0.5
    y = i / n
    r = np.sqrt(1.0 - y * y)
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([r * np.cos(phi), y, r * np.sin(phi)], 1)


def fit_weights(directions: np.ndarray) -> np.ndarray:
    """(n, 3) least-squares weights: ``visibilities (n,) @ weights`` gives (a, bx, bz)."""
    d = np.asarray(directions, np.float64)
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"directions must be (n, 3), got {d.shape}")
    design = np.stack([np.ones(len(d)), d[:, 0], d[:, 2]], 1)
    return np.linalg.pinv(design).T


def light_matrix(bounds: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """(4, 4) orthographic world -> clip matrix looking at the (2, 3) box from ``direction``."""
    lo, hi = np.asarray(bounds, np.float64)
    c = 0.5 * (lo + hi)
    r = 0.5 * float(np.linalg.norm(hi - lo)) + 1e-3
    d = np.asarray(direction, np.float64)
    return orthographic(r, r, 0.0, 2 * r) @ look_at(c + d / np.linalg.norm(d) * r, c)


def decode(encoded: np.ndarray) -> np.ndarray:
    """(..., 3) float (a, bx, bz) of (..., >=3) uint8 encoded visibility."""
    e = np.asarray(encoded)[..., :3].astype(np.float32) / 255.0
    return np.concatenate([e[..., :1], e[..., 1:] * 2.0 - 1.0], -1)


class Occluder:
    """A plant's triangles on the GPU (leaves alpha-tested), drawn into depth maps.

    Owns its GL objects; :meth:`release` frees them.
    """

    def __init__(self, ctx: moderngl.Context, model: PlantModel):
        self.ctx = ctx
        self.bounds = model.bounds()
        self.prog = load_program(ctx, "shadow.vert", "shadow.frag")
        self._vbo = ctx.buffer(np.hstack([model.positions, model.uvs]).astype("f4").tobytes())
        self._parts = []
        for mi, mat in enumerate(model.materials):
            tris = model.triangles[model.material == mi]
            if len(tris):
                ibo = ctx.buffer(tris.astype("u4").tobytes())
                vao = ctx.vertex_array(self.prog, [(self._vbo, "3f 2f", "in_position", "in_texcoord_0")], ibo,
                                       skip_errors=True)
                self._parts.append((vao, ibo, upload_material_texture(ctx, mat), mat.is_leaf, tris.size))

    def draw(self, m_light: np.ndarray) -> None:
        """Depth of every triangle into the bound framebuffer's viewport."""
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        set_uniforms(self.prog, {"m_light": m_light, "texture0": 0})
        for vao, _, tex, leaf, n in self._parts:
            tex.use(0)
            set_uniforms(self.prog, {"is_leaf": leaf})
            vao.render(moderngl.TRIANGLES, vertices=n)

    def depth_map(self, direction: np.ndarray, size: int = 2048) -> tuple[moderngl.Texture, np.ndarray]:
        """A comparison depth texture of the plant seen from ``direction`` (3,) and its (4, 4)
        world -> clip matrix; the caller releases the texture."""
        m = light_matrix(self.bounds, direction)
        depth = self.ctx.depth_texture((size, size))
        depth.compare_func = "<="
        depth.filter = (moderngl.LINEAR, moderngl.LINEAR)
        fbo = self.ctx.framebuffer(depth_attachment=depth)
        try:
            fbo.use()
            self.ctx.viewport = (0, 0, size, size)
            fbo.clear(depth=1.0)
            self.draw(m)
        finally:
            fbo.release()
        return depth, m

    def release(self) -> None:
        for vao, ibo, tex, _, _ in self._parts:
            vao.release()
            ibo.release()
            tex.release()
        self._vbo.release()
        self._parts = []


class VisibilityBaker:
    """The plant's depth from every direction of :func:`visibility_directions`, and the
    pass that turns world points into encoded visibility. Owns its GL objects."""

    def __init__(self, ctx: moderngl.Context, model: PlantModel, n: int = N_DIRECTIONS, tile: int = TILE_SIZE):
        self.ctx = ctx
        dirs = visibility_directions(n)
        cols = int(np.ceil(np.sqrt(n)))
        rows = int(np.ceil(n / cols))
        occ = Occluder(ctx, model)
        self.maps = ctx.depth_texture((cols * tile, rows * tile))
        self.maps.compare_func = "<="
        self.maps.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.maps.repeat_x = self.maps.repeat_y = False
        fbo = ctx.framebuffer(depth_attachment=self.maps)
        lookup = []
        try:
            fbo.use()
            fbo.clear(depth=1.0)
            for k, d in enumerate(dirs):
                col, row = k % cols, k // cols
                m = light_matrix(occ.bounds, d)
                ctx.viewport = (col * tile, row * tile, tile, tile)
                occ.draw(m)
                # clip -> this tile's texture coordinates, depth -> [0, 1]
                to_tex = np.diag([0.5 / cols, 0.5 / rows, 0.5, 1.0])
                to_tex[:3, 3] = [(col + 0.5) / cols, (row + 0.5) / rows, 0.5]
                lookup.append(to_tex @ m)
        finally:
            fbo.release()
            occ.release()
        self.prog = load_program(ctx, "fullscreen.vert", "visibility.frag", {"VIS_DIRECTIONS": n})
        self.prog["m_lookup"].write(np.ascontiguousarray(np.transpose(lookup, (0, 2, 1)), "f4").tobytes())
        self.prog["weights"].write(np.ascontiguousarray(fit_weights(dirs), "f4").tobytes())
        set_uniforms(self.prog, {"positions": 0, "maps": 1, "bias": BIAS_TEXELS / tile})
        self._vao = ctx.vertex_array(self.prog, [])

    def encode(self, positions: moderngl.Texture) -> np.ndarray:
        """(H, W, 4) uint8 encoded visibility of each texel of ``positions`` (an RGBA32F texture of
        world points, alpha > 0 where covered; 0 elsewhere), in GL row order (bottom row first)."""
        w, h = positions.size
        out = self.ctx.texture((w, h), 4)
        fbo = self.ctx.framebuffer([out])
        try:
            fbo.use()
            self.ctx.viewport = (0, 0, w, h)
            self.ctx.disable(moderngl.DEPTH_TEST)
            fbo.clear(0.0, 0.0, 0.0, 0.0)
            positions.use(0)
            self.maps.use(1)
            self._vao.render(moderngl.TRIANGLES, vertices=3)
            return np.frombuffer(out.read(alignment=1), np.uint8).reshape(h, w, 4).copy()
        finally:
            fbo.release()
            out.release()

    def at_points(self, points: np.ndarray) -> np.ndarray:
        """(N, 4) uint8 encoded visibility of (N, 3) world points."""
        p = np.asarray(points, np.float32)
        if p.ndim != 2 or p.shape[1] != 3:
            raise ValueError(f"points must be (N, 3), got {p.shape}")
        w = 1024
        h = max(1, -(-len(p) // w))
        data = np.zeros((h * w, 4), np.float32)
        data[:len(p), :3] = p
        data[:len(p), 3] = 1.0
        tex = self.ctx.texture((w, h), 4, data.tobytes(), dtype="f4")
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        try:
            return self.encode(tex).reshape(-1, 4)[:len(p)]
        finally:
            tex.release()

    def release(self) -> None:
        self._vao.release()
        self.maps.release()


def vertex_visibility(ctx: moderngl.Context, model: PlantModel) -> np.ndarray:
    """(V, 3) float32 encoded visibility / 255 at every vertex of ``model``: the geometry's
    ``in_visibility``, quantised as the atlases are so that both shade alike."""
    baker = VisibilityBaker(ctx, model)
    try:
        return baker.at_points(model.positions)[:, :3].astype(np.float32) / 255.0
    finally:
        baker.release()
