"""The standard image metric: a billboard cloud against its geometry, unlit.

Both are drawn as unlit albedo from ``n_views`` orthographic directions with
elevation at least ``min_elevation`` (Fibonacci spiral), ``size`` pixels with
4 x 4 supersampled coverage, and compared per view by

- soft IoU of the coverage: sum(min) / sum(max);
- SSIM (scikit-image, RGB, whole frame) of the pictures composited on mid-grey;
- RMSE of the composited RGB over the pixels either covers (0..1);
- mean colour difference (0..255 levels) over the pixels both cover at least half.

The floor is the geometry against itself shifted by a quarter pixel: no
approximation can be expected to beat it, so every table prints it beside the numbers.
"""
from __future__ import annotations

from functools import cached_property

import moderngl
import numpy as np
from skimage.metrics import structural_similarity

from shared.cloud.asset import BillboardCloud
from shared.gl.shaders import load_program
from shared.gl.upload import set_uniforms, upload_texture
from shared.plant.model import PlantModel
from shared.render.camera import look_at, orthographic
from shared.render.materials import upload_material_texture

from .bake.gl_objects import GLObjects

SUPERSAMPLE = 4
GREY = 0.5
KEYS = ("iou", "ssim", "rmse", "color_diff")


def metric_directions(n: int = 32, min_elevation: float = -30.0) -> np.ndarray:
    """(n, 3) unit directions from the plant toward the eye, evenly spread over the
    part of the sphere at elevation >= ``min_elevation`` degrees (y up)."""
    if n < 1:
        raise ValueError(f"n_views {n!r} must be >= 1")
    if not -90.0 <= min_elevation < 90.0:
        raise ValueError(f"min_elevation {min_elevation!r} must be in [-90, 90)")
    i = np.arange(n) + 0.5
    y0 = np.sin(np.radians(min_elevation))
    y = 1.0 - (1.0 - y0) * i / n  # equal-area bands from the top down
    r = np.sqrt(np.clip(1.0 - y * y, 0.0, 1.0))
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([r * np.cos(phi), y, r * np.sin(phi)], 1)


def view_of(center: np.ndarray, radius: float, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(projection, view) 4x4 of the orthographic camera that sees the sphere (``center``,
    ``radius``) whole from the unit ``direction`` (from the plant toward the eye)."""
    up = (0.0, 0.0, -1.0) if abs(direction[1]) > 0.99 else (0.0, 1.0, 0.0)
    r = float(radius)
    return orthographic(r, r, r * 0.5, r * 3.5), look_at(center + direction * 2 * r, center, up=up)


def downsample(hi: np.ndarray, factor: int = SUPERSAMPLE) -> tuple[np.ndarray, np.ndarray]:
    """A (H*f, W*f, 4) uint8 render -> (coverage (H, W) in [0, 1], colour (H, W, 3) in [0, 1]
    averaged over the covered samples)."""
    h, w = hi.shape[0] // factor, hi.shape[1] // factor
    blocks = hi[:h * factor, :w * factor].reshape(h, factor, w, factor, 4).astype(np.float64)
    cov = coverage(hi, factor)
    rgb = (blocks[..., :3] / 255.0 * (blocks[..., 3:] > 127)).sum(axis=(1, 3))
    rgb /= np.maximum(cov * factor * factor, 1)[..., None]
    return cov, rgb


def composite(cov: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) in [0, 1]: the colour over mid-grey by coverage."""
    return rgb * cov[..., None] + GREY * (1.0 - cov[..., None])


def soft_iou(ca: np.ndarray, cb: np.ndarray) -> float:
    """sum(min) / sum(max) of two (H, W) coverages in [0, 1] (1 where both are empty)."""
    union = np.maximum(ca, cb)
    return float(np.minimum(ca, cb).sum() / union.sum()) if union.sum() > 0 else 1.0


def compare_coverage(ref_hi: np.ndarray, test_hi: np.ndarray) -> float:
    """Only the soft IoU of :func:`compare` (no colour, no SSIM)."""
    return soft_iou(coverage(ref_hi), coverage(test_hi))


def coverage(hi: np.ndarray, factor: int = SUPERSAMPLE) -> np.ndarray:
    """(H, W) coverage in [0, 1] of a supersampled (H*f, W*f, 4) uint8 render."""
    h, w = hi.shape[0] // factor, hi.shape[1] // factor
    return (hi[:h * factor, :w * factor, 3] > 127).reshape(h, factor, w, factor).mean(axis=(1, 3))


def compare(ref_hi: np.ndarray, test_hi: np.ndarray) -> dict:
    """The metric's numbers between two supersampled (H*4, W*4, 4) uint8 renders."""
    ca, ra = downsample(ref_hi)
    cb, rb = downsample(test_hi)
    union = np.maximum(ca, cb)
    iou = soft_iou(ca, cb)
    pa, pb = composite(ca, ra), composite(cb, rb)
    ssim = float(structural_similarity(pa, pb, channel_axis=2, data_range=1.0))
    any_cov = union > 0
    rmse = float(np.sqrt(np.mean((pa[any_cov] - pb[any_cov]) ** 2))) if any_cov.any() else 0.0
    both = (ca >= 0.5) & (cb >= 0.5)
    diff = float(np.abs(ra[both] - rb[both]).mean() * 255.0) if both.any() else 0.0
    return {"iou": iou, "ssim": ssim, "rmse": rmse, "color_diff": diff}


def shifted(hi: np.ndarray, factor: int = SUPERSAMPLE) -> np.ndarray:
    """The render moved right by a quarter of an output pixel (one sample), empty where it came from."""
    step = max(1, factor // 4)
    out = np.zeros_like(hi)
    out[:, step:] = hi[:, :-step]
    return out


def mean_rows(rows: list[dict]) -> dict:
    """Per-key mean, and the worst view's IoU and index."""
    out = {k: float(np.mean([r[k] for r in rows])) for k in KEYS}
    worst = int(np.argmin([r["iou"] for r in rows]))
    out.update(worst_view=worst, worst_iou=float(rows[worst]["iou"]))
    return out


class AlbedoMetric:
    """Renders a model's reference views once; :meth:`score` compares any number of clouds with them."""

    def __init__(self, ctx: moderngl.Context, model: PlantModel, n_views: int = 32, size: int = 256,
                 min_elevation: float = -30.0):
        if not 16 <= size <= 2048:
            raise ValueError(f"size {size!r} must be within 16..2048")
        self.ctx = ctx
        self.size = int(size)
        self.directions = metric_directions(n_views, min_elevation)
        lo, hi = model.bounds()
        self.center = 0.5 * (lo + hi)
        self.radius = 0.5 * float(np.linalg.norm(hi - lo)) * 1.02 + 1e-6
        self._geo = load_program(ctx, "albedo.vert", "albedo.frag")
        self._cloud = load_program(ctx, "albedo.vert", "albedo.frag", {"CLOUD": 1})
        self.reference = self.render_mesh(np.hstack([model.positions, model.normals, model.uvs]),
                                          [model.triangles[model.material == mi] for mi in range(len(model.materials))],
                                          model.materials)

    @cached_property
    def floor(self) -> dict:
        """:func:`mean_rows` of the geometry against itself a quarter pixel off."""
        return mean_rows([compare(r, shifted(r)) for r in self.reference])

    def render_mesh(self, vertices: np.ndarray, triangles: list, materials) -> list[np.ndarray]:
        """Supersampled (4H, 4W, 4) uint8 renders per view of a mesh drawn as the geometry is:
        (V, 8) vertices (position, normal, uv), one (k, 3) index array per material (empty: none)."""
        ctx = self.ctx
        px = self.size * SUPERSAMPLE
        with GLObjects() as gl:
            fbo = self._target(gl, px)
            vbo = gl.own(ctx.buffer(np.asarray(vertices, "f4").tobytes()))
            parts = []
            for tris, mat in zip(triangles, materials):
                if len(tris) == 0:
                    continue
                ibo = gl.own(ctx.buffer(np.asarray(tris, "u4").tobytes()))
                vao = gl.own(ctx.vertex_array(self._geo, [(vbo, "3f 3f 2f", "in_position", "in_normal",
                                                           "in_texcoord_0")], ibo, skip_errors=True))
                tex = gl.own(upload_material_texture(ctx, mat, srgb=False))
                parts.append((vao, tex, 0.5 if mat.is_leaf else 0.0))
            return [self._render(fbo, px, self._geo, parts, d) for d in self.directions]

    def _target(self, gl: GLObjects, px: int):
        ctx = self.ctx
        return gl.own(ctx.framebuffer([gl.own(ctx.renderbuffer((px, px), 4))], gl.own(ctx.depth_renderbuffer((px, px)))))

    def _render(self, fbo, px: int, prog, parts, direction: np.ndarray) -> np.ndarray:
        proj, view = view_of(self.center, self.radius, direction)
        fbo.use()
        self.ctx.viewport = (0, 0, px, px)
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        set_uniforms(prog, {"m_proj": proj, "m_view": view,
                            "view_forward": -direction, "texture0": 0, "texture1": 1})
        for vao, tex, cutoff, *back in parts:
            tex.use(0)
            if back:
                back[0].use(1)
            set_uniforms(prog, {"alpha_cutoff": cutoff, "has_back": bool(back) and back[1]})
            vao.render(moderngl.TRIANGLES)
        img = np.frombuffer(fbo.read(components=4, alignment=1), np.uint8).reshape(px, px, 4)
        return img[::-1].copy()

    def render_cloud(self, cloud: BillboardCloud) -> list[np.ndarray]:
        """The cloud's supersampled (4H, 4W, 4) uint8 render per view."""
        ctx = self.ctx
        n = cloud.n_billboards
        verts = np.hstack([cloud.corners.reshape(-1, 3), np.repeat(cloud.normals, 4, axis=0),
                           cloud.quad_uvs().reshape(-1, 2)]).astype("f4")
        tris = (np.array([[0, 1, 2], [0, 2, 3]])[None] + 4 * np.arange(n)[:, None, None]).astype("u4")
        px = self.size * SUPERSAMPLE
        with GLObjects() as gl:
            fbo = self._target(gl, px)
            vbo, ibo = gl.own(ctx.buffer(verts.tobytes())), gl.own(ctx.buffer(tris.tobytes()))
            vao = gl.own(ctx.vertex_array(self._cloud, [(vbo, "3f 3f 2f", "in_position", "in_normal",
                                                         "in_texcoord_0")], ibo, skip_errors=True))
            front = gl.own(upload_texture(ctx, cloud.color, repeat=False, alpha_cutoff=0.5, alpha_max=254))
            has_back = cloud.back.shape == cloud.color.shape
            back = gl.own(upload_texture(ctx, cloud.back if has_back else cloud.color, repeat=False))
            parts = [(vao, front, 0.5, back, has_back)]
            return [self._render(fbo, px, self._cloud, parts, d) for d in self.directions]

    def score(self, cloud: BillboardCloud, per_view: bool = False, renders: list | None = None) -> dict:
        """Mean metrics over the views (and ``views``: one row per view when ``per_view``);
        ``renders``: the cloud's :meth:`render_cloud`, when the caller has them already."""
        renders = self.render_cloud(cloud) if renders is None else renders
        rows = [compare(ref, img) for ref, img in zip(self.reference, renders)]
        out = mean_rows(rows)
        if per_view:
            out["views"] = rows
        return out

    def picture(self, hi: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8 of a supersampled render composited on mid-grey."""
        return (composite(*downsample(hi)) * 255.0 + 0.5).astype(np.uint8)

    def difference(self, ref_hi: np.ndarray, test_hi: np.ndarray) -> np.ndarray:
        """(H, W, 3) uint8: red where only the geometry covers, blue where only the cloud does, grey both."""
        ca, _ = downsample(ref_hi)
        cb, _ = downsample(test_hi)
        both = np.minimum(ca, cb)
        img = np.ones(ca.shape + (3,)) * 1.0
        img -= both[..., None] * 0.45
        img[..., 1] -= (ca - both) + (cb - both)
        img[..., 2] -= ca - both
        img[..., 0] -= cb - both
        return (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)
