"""Plans chosen by what they look like: candidate clouds judged against the geometry's image.

The planners score plans by a per-triangle plane error (:mod:`shared.cloud.planes`), which
sees each leaf alone. Where leaves overlap, what a cloud loses also depends on how its
planes' orientations are spread over the views (:mod:`shared.cloud.slabs`), and there the
plane error ranks the candidates wrongly: on the oak at 64 quads the three-axis slabs have
less tilt and less depth error than the planner's layers and 0.037 less IoU. So a cloud is
planned more than one way, and the plan kept is the one whose picture is closest to the
plant's: every candidate's triangles are turned, grown and moved onto their planes as the
bake will have them (:func:`moved_geometry`; the atlas adds almost nothing to that error,
measured in docs/quality.md) and drawn from a few views, and the highest mean IoU of the
coverage (per pixel) against the plant's own views wins (ties: the first candidate).

The views are the metric's spiral (:func:`server.metric.metric_directions`) at a smaller
count than the evaluator's (6 to 16 against 32), so the choice does not fit the
evaluation's own views.
"""
from __future__ import annotations

import moderngl
import numpy as np

from shared.plant.model import PlantModel

# Views of 256 x 256 pixels, coverage per pixel: not averaged over blocks, which would
# forgive a leaf moved by less than a block (at 64 px averaged over 4 x 4 the planner's layers
# scored 0.10 below their full-metric IoU on the birch and the oak, the slabs 0.03). On the 9
# test models the selection views rank the candidates as the full metric (32 views, 256 px,
# 4 x 4 samples) does (bench/plan_candidates.py, docs/quality.md).
SELECT_SIZE = 256
# Views: as many as a fixed number of triangle-views buys, 6 to 16. A view costs a draw of
# the whole plant per candidate (27 ms for the oak's 111k triangles here), so the oak gets
# 6 and stays within its 5 s build; the hazel (8.6k triangles) gets 16, and there 6 views
# had kept the planner's layers where the full metric had the slabs 0.015 ahead.
SELECT_TRIANGLE_VIEWS = 700_000
SELECT_VIEWS = (6, 16)


def selection_views(n_triangles: int) -> int:
    """How many views judge the candidates of a plant of ``n_triangles``."""
    lo, hi = SELECT_VIEWS
    return int(np.clip(SELECT_TRIANGLE_VIEWS // max(int(n_triangles), 1), lo, hi))


def moved_geometry(model: PlantModel, plans, turn_leaves: bool, grow: float, onto_planes=True):
    """What the bake sees of ``plans``, as geometry: ((V, 8) float32 vertices, one (k, 3) index
    array per material). With ``turn_leaves`` leaves are turned to face their plane and grown
    by ``grow`` (:func:`server.bake.cloud_baker.bake_vertices`); with ``onto_planes`` every
    vertex is then moved along its plane's normal onto it (True: all; or the kinds of
    material moved, of "leaf" and "bark": bench/cloud_losses.py moves them one at a time)."""
    from .cloud_baker import bake_vertices

    kinds = {"leaf", "bark"} if onto_planes is True else set(onto_planes or ())
    if kinds - {"leaf", "bark"}:
        raise ValueError(f"onto_planes {onto_planes!r} must be a bool or kinds of 'leaf' and 'bark'")
    verts, draws, _ = bake_vertices(model, plans, turn_leaves, grow)
    if kinds:
        pos = verts[:, :3].astype(np.float64)
        for plan, mi, first, count in draws:
            if ("leaf" if model.materials[mi].is_leaf else "bark") not in kinds:
                continue
            pl = plans[plan]
            n = pl.normal / np.linalg.norm(pl.normal)
            seg = pos[first:first + count]
            seg -= ((seg - pl.corners.mean(0)) @ n)[:, None] * n[None]
        verts[:, :3] = pos
    per_material = []
    for mi in range(len(model.materials)):
        idx = [np.arange(f, f + c) for _, m, f, c in draws if m == mi]
        per_material.append(np.concatenate(idx).reshape(-1, 3) if idx else np.zeros((0, 3), np.int64))
    return verts, per_material


class CoverageViews:
    """Where a mesh covers, seen from ``n_views`` directions of the metric's spiral at
    ``size`` x ``size`` pixels, the plant's views drawn once as the reference.

    Every view of a mesh is one instanced draw per material into its tile of one
    framebuffer (``albedo.vert`` with VIEWS, ``albedo.frag`` with COVERAGE: no depth, no
    colour). On llvmpipe that costs half of a draw and a read per view (111k triangles,
    6 views of 256 px: 0.16 s against 0.32 s). Owns the materials' textures until
    :meth:`close` (or the end of a ``with`` block).
    """

    def __init__(self, ctx: moderngl.Context, model: PlantModel, n_views: int | None = None, size: int = SELECT_SIZE):
        from server.metric import metric_directions, view_of

        if not 16 <= size <= 1024:
            raise ValueError(f"size {size!r} must be within 16..1024")
        self.ctx, self.size = ctx, int(size)
        n_views = selection_views(model.n_triangles) if n_views is None else int(n_views)
        if not 1 <= n_views <= 32:
            raise ValueError(f"n_views {n_views!r} must be within 1..32")
        self.directions = metric_directions(n_views)
        lo, hi = model.bounds()
        center = 0.5 * (lo + hi)
        radius = 0.5 * float(np.linalg.norm(hi - lo)) * 1.02 + 1e-6
        cams = [view_of(center, radius, d) for d in self.directions]
        self.proj, self.views = cams[0][0], np.array([v for _, v in cams])
        self.cols = int(np.ceil(np.sqrt(n_views)))
        self.rows = int(np.ceil(n_views / self.cols))
        from shared.gl.shaders import load_program
        from shared.render.materials import upload_material_texture
        self.prog = load_program(ctx, "albedo.vert", "albedo.frag", {"VIEWS": n_views, "TILES_X": self.cols,
                                                                      "COVERAGE": 1})
        # The materials' textures, once for every mesh drawn (released by close()).
        self._textures = [upload_material_texture(ctx, m, srgb=False) for m in model.materials]
        self.reference = self.render(np.hstack([model.positions, model.normals, model.uvs]),
                                     [model.triangles[model.material == mi] for mi in range(len(model.materials))],
                                     model.materials)

    def render(self, vertices: np.ndarray, triangles: list, materials) -> np.ndarray:
        """(V, size, size) bool coverage of a mesh, rows from the bottom as GL reads them
        (the metric's pictures are flipped to the top first): (N, 8) vertices (position,
        normal, uv), one (k, 3) index array per material (empty: none)."""
        from shared.gl.upload import set_uniforms

        from .gl_objects import GLObjects

        if len(triangles) != len(self._textures):
            raise ValueError(f"{len(triangles)} index arrays for {len(self._textures)} materials")

        ctx, s = self.ctx, self.size
        w, h = s * self.cols, s * self.rows
        with GLObjects() as gl:
            fbo = gl.own(ctx.framebuffer([gl.own(ctx.renderbuffer((w, h), 1))]))
            fbo.use()
            ctx.viewport = (0, 0, w, h)
            fbo.clear(0.0, 0.0, 0.0, 0.0)
            ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
            set_uniforms(self.prog, {"m_proj": self.proj, "tile_scale": (1.0 / self.cols, 1.0 / self.rows),
                                     "texture0": 0})
            self.prog["m_views"].write(np.ascontiguousarray(self.views.transpose(0, 2, 1), "f4").tobytes())
            vbo = gl.own(ctx.buffer(np.asarray(vertices, "f4").tobytes()))
            for tris, mat, tex in zip(triangles, materials, self._textures):
                if len(tris) == 0:
                    continue
                ibo = gl.own(ctx.buffer(np.asarray(tris, "u4").tobytes()))
                vao = gl.own(ctx.vertex_array(self.prog, [(vbo, "3f 3f 2f", "in_position", "in_normal",
                                                           "in_texcoord_0")], ibo, skip_errors=True))
                tex.use(0)
                set_uniforms(self.prog, {"alpha_cutoff": 0.5 if mat.is_leaf else 0.0})
                vao.render(moderngl.TRIANGLES, instances=len(self.views))
            img = np.frombuffer(fbo.read(components=1, alignment=1), np.uint8).reshape(h, w) > 127
            ctx.enable(moderngl.DEPTH_TEST)  # as every pass leaves it
        tiles = img.reshape(self.rows, s, self.cols, s).transpose(0, 2, 1, 3).reshape(-1, s, s)
        return tiles[:len(self.views)]

    def close(self) -> None:
        """Release the textures."""
        for t in self._textures:
            t.release()
        self._textures = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def iou(self, covered: np.ndarray) -> float:
        """Mean over the views of the IoU of (V, size, size) bool coverage against the plant's."""
        inter = (covered & self.reference).sum(axis=(1, 2))
        union = (covered | self.reference).sum(axis=(1, 2))
        return float(np.mean(np.where(union > 0, inter / np.maximum(union, 1), 1.0)))


def plan_iou(views: CoverageViews, model: PlantModel, plans, turn_leaves: bool, grow: float,
             onto_planes: bool = True) -> float:
    """Mean IoU of :func:`moved_geometry`'s coverage against the plant's in ``views``."""
    verts, per_material = moved_geometry(model, plans, turn_leaves, grow, onto_planes)
    return views.iou(views.render(verts, per_material, model.materials))


def select_plans(ctx: moderngl.Context, model: PlantModel, candidates: list, turn_leaves: bool, grow: float,
                 n_views: int | None = None, size: int = SELECT_SIZE):
    """The candidate whose moved geometry looks most like ``model`` (``n_views``: default
    :func:`selection_views`): candidates [(name, plans, info)], returns (plans, info) with
    ``info["selected"]`` its name and
    ``info["candidates"]`` every candidate's IoU and quad count."""
    if not candidates:
        raise ValueError("select_plans needs at least one candidate")
    if len(candidates) == 1:
        name, plans, info = candidates[0]
        return plans, {**info, "selected": name}
    with CoverageViews(ctx, model, n_views=n_views, size=size) as views:
        scores = [plan_iou(views, model, plans, turn_leaves, grow) for _, plans, _ in candidates]
    best = int(np.argmax(scores))  # the first of equals
    name, plans, info = candidates[best]
    return plans, {**info, "selected": name,
                   "candidates": {n: {"iou": round(s, 4), "quads": len(p)} for (n, p, _), s in zip(candidates, scores)}}
