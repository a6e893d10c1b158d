"""Build and bake a billboard cloud for a plant model.

plan (shared.cloud.billboards) -> atlas layout -> one GL pass per billboard into
the atlas attachments -> the visibility of each texel's world point
(shared.render.visibility) -> read back, dither the alpha, dilate the colours.
"""
from __future__ import annotations

import time

import moderngl
import numpy as np

from shared.cloud.asset import BillboardCloud, cloud_id
from shared.cloud.billboards import (CLUSTERS_BESIDE_SLABS, CLUSTERS_BESIDE_SLABS_FROM, plan_billboards,
                                     slab_billboards)
from shared.cloud.dither import dither_alpha
from shared.cloud.params import DEFAULTS, build_params  # noqa: F401  (DEFAULTS: the CLI's help)
from shared.gl.context import create_context
from shared.gl.shaders import load_program
from shared.gl.upload import set_uniforms
from shared.plant.model import PlantModel
from shared.render.camera import look_at, orthographic
from shared.render.lighting import Light, sun_direction
from shared.render.materials import upload_material_texture
from shared.render.visibility import Occluder, VisibilityBaker

from .atlas import atlas_size_for, dilate_rgba, layout, nearest_flat
from .gl_objects import GLObjects


def build_cloud(model: PlantModel, ctx: moderngl.Context | None = None, progress=None, known_id: str | None = None,
                **params) -> BillboardCloud:
    """Build the cloud of ``model``; ``params`` as :data:`shared.cloud.params.DEFAULTS`.

    ``known_id``: the id the cloud is known by (the server passes its recipe's asset id,
    so a served cloud has one id); by default the hash of the model and the full parameters.

    ``progress`` is an optional callable(stage: str, done: int, total: int).
    """
    p = build_params(**params)
    timings = {}
    t0 = time.perf_counter()
    ctx = ctx or create_context(window=False)
    plans, info, target = plan_cloud(model, p, ctx, progress)
    timings["plan_s"] = time.perf_counter() - t0
    corners = np.array([pl.corners for pl in plans])
    normals = np.array([pl.normal for pl in plans])
    ext = np.stack([np.linalg.norm(corners[:, 1] - corners[:, 0], axis=1),
                    np.linalg.norm(corners[:, 3] - corners[:, 0], axis=1)], 1)
    size = atlas_size_for(np.maximum(ext, 1e-3), target, p["min_atlas_size"], p["atlas_size"])
    rects_px, density = layout(np.maximum(ext, 1e-3), atlas_size=size, max_density=target)

    t0 = time.perf_counter()
    color, normal, prelit, visibility, back = _bake(ctx, model, plans, rects_px, size, sun_direction(*p["prelit_sun"]),
                                                    p["turn_leaves"] and p["leaf_grow"], progress, timings)
    timings["bake_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    mask = color[..., 3] > 0
    alpha = dither_alpha(mask)
    near = nearest_flat(mask)
    color_raw = color
    color = dilate_rgba(color, near, alpha)
    prelit = dilate_rgba(prelit, near, alpha)
    # The back shows where the front does: same coverage, its own colour. Where its own bake
    # missed a texel the front covers (an edge rasterised a texel apart), the front's colour
    # fills in, so the front's nearest texels serve both: one distance transform, not two
    # (0.4 to 0.8 s of a 2048 atlas).
    back = dilate_rgba(np.where(back[..., 3:] > 0, back, color_raw), near, alpha)
    normal = dilate_rgba(normal, near)
    visibility = dilate_rgba(visibility, near, alpha)
    timings["post_s"] = time.perf_counter() - t0

    x, y, w, h = rects_px.T.astype(np.float64)
    rects = np.stack([x / size, y / size, (x + w) / size, (y + h) / size], 1)
    mats = {("leaf" if m.is_leaf else "bark"): {"specular": m.specular, "shininess": m.shininess,
                                                  "translucency": m.translucency} for m in model.materials}
    meta = {
        "id": known_id or cloud_id(model.content_hash(), p),
        "params": p,
        "model_hash": model.content_hash(),
        "model_name": model.name,
        "n_billboards": len(plans),
        "bounds": model.bounds().tolist(),
        "texels_per_metre": density,
        "texel_target": target,
        "atlas_fill": float(mask.mean()),
        "rect_fill": float((rects_px[:, 2] * rects_px[:, 3]).sum() / size ** 2),
        "materials": mats,
        **info,
    }
    cloud = BillboardCloud(corners=corners, normals=normals, clusters=[pl.cluster for pl in plans],
                           rects=rects, color=color, normal=normal, prelit=prelit, back=back,
                           visibility=visibility, meta=meta)
    # Timings are not part of the asset: its bytes must not change from bake to bake.
    cloud.timings = {k: round(v, 4) for k, v in timings.items()}
    return cloud


def plan_cloud(model: PlantModel, p: dict, ctx: moderngl.Context | None = None, progress=None):
    """The billboards of a cloud with the full parameters ``p`` (:func:`build_params`): (plans,
    the planner's info, the texel target in texels per metre). With ``p["slab_families"]``
    (the default method only) there are candidates (:func:`candidate_plans`) and the plan
    whose picture is nearest the plant's is kept (:mod:`server.bake.select`; ``ctx`` draws
    them, a new headless context if None). ``progress``: callable("plan", done, total)
    after each candidate and the choice."""
    candidates, target = candidate_plans(model, p, progress)
    if len(candidates) == 1:
        return candidates[0][1], candidates[0][2], target
    from .select import select_plans
    plans, info = select_plans(ctx or create_context(window=False), model, candidates, p["turn_leaves"],
                               p["leaf_grow"])
    if progress:
        progress("plan", len(candidates) + 1, len(candidates) + 1)
    return plans, info, target


def candidate_plans(model: PlantModel, p: dict, progress=None):
    """([(name, plans, info)], texel target in texels per metre): the planner's plan alone, or,
    with ``p["slab_families"]`` and the default method, the planner's (from a budget of
    :data:`shared.cloud.billboards.CLUSTERS_BESIDE_SLABS_FROM` its clusters only) and the
    plant on each slab family set."""
    lo, hi = model.bounds()
    target = p["texels_across"] / max(float(np.linalg.norm(hi - lo)), 1e-6)
    families = p.get("slab_families") or []
    # The default method only: the others are compared with it as they plan (the quality report).
    select = bool(families) and p["method"] == DEFAULTS["method"] and p["crossed_triangles"] == "best"
    steps = 2 + len(families) if select else 1
    clusters_only = select and p["refine"] and p["n_billboards"] >= CLUSTERS_BESIDE_SLABS_FROM

    def step(done: int) -> None:
        if progress:
            progress("plan", done, steps)

    step(0)
    plans, info = plan_billboards(model, p["method"], p["n_billboards"], random_state=p["random_state"],
                                  flat_threshold=p["flat_threshold"], crossed_triangles=p["crossed_triangles"],
                                  box_method=p["box_method"], refine=p["refine"],
                                  texels=(p["atlas_size"] ** 2, target), trunk_pair_from=p["trunk_pair_from"],
                                  cluster_fractions=CLUSTERS_BESIDE_SLABS if clusters_only else None)
    step(1)
    if not select:
        return [("planner", plans, info)], target
    candidates = [("clusters" if clusters_only else "planner", plans, info)]
    for i, f in enumerate(families):
        candidates.append((f"slabs:{f}", *slab_billboards(model, p["n_billboards"], f, p["trunk_pair_from"])))
        step(2 + i)
    return candidates, target


def _bake(ctx, model, plans, rects_px, size, sun, turn_leaves: float, progress, timings: dict):
    """Render every plan into its atlas rectangle from the front and from behind:
    [colour, normal, pre-lit, visibility, back colour], each (size, size, 4) uint8.
    ``turn_leaves``: 0 to bake leaves where they are, else the factor turned leaves grow by.
    Adds the visibility's share of the time to ``timings['visibility_s']``."""
    with GLObjects() as gl:
        return _bake_into(ctx, gl, model, plans, rects_px, size, sun, turn_leaves, progress, timings)


def bake_vertices(model: PlantModel, plans, turn_leaves: bool, grow: float = 1.0):
    """Unindexed (3M, 8) float32 position, normal, uv of every plan's triangles, grouped by plan
    and material, with [(plan, material, first, count)] draws and each plan's slab half depth.

    With ``turn_leaves`` each leaf is turned parallel to its plane about its centre
    (:func:`shared.cloud.planes.turn_onto_planes`); its normals are kept, so the normal
    texture still shades it as it was, and scaled by ``grow`` about its centre.
    """
    from shared.cloud.planes import leaf_groups, turn_onto_planes

    order = np.concatenate([pl.triangles for pl in plans])
    plan_of = np.repeat(np.arange(len(plans)), [len(pl.triangles) for pl in plans])
    mats = model.material[order]
    tri = model.triangles[order]
    pos = model.positions[tri].astype(np.float64)
    leaf = np.array([model.materials[m].is_leaf for m in range(len(model.materials))])[mats]
    if turn_leaves and leaf.any():
        # A leaf split over two planes turns as two pieces, each onto its own plane.
        pieces = leaf_groups(tri[leaf], len(model.positions)) * len(plans) + plan_of[leaf]
        _, pieces = np.unique(pieces, return_inverse=True)
        plane_n = np.array([pl.normal for pl in plans])[plan_of[leaf]]
        # Growing makes up for the gaps that leaves at many depths fill for each other:
        # a leaf that fills its billboard alone has none, and keeps its size.
        quad_area = np.array([np.linalg.norm(np.cross(pl.corners[1] - pl.corners[0], pl.corners[3] - pl.corners[0]))
                              for pl in plans])
        v = pos[leaf]
        piece_area = np.bincount(pieces, weights=0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1))
        alone = np.clip(piece_area[pieces] / quad_area[plan_of[leaf]], 0.0, 1.0)
        pos[leaf] = turn_onto_planes(v, pieces, plane_n, 1.0 + (grow - 1.0) * (1.0 - alone)[:, None, None])
    # Each plan's slab half depth: its triangles are one run of ``order``.
    normal = np.array([pl.normal / np.linalg.norm(pl.normal) for pl in plans])
    centre = np.array([pl.corners.mean(0) for pl in plans])
    off = np.abs(np.einsum("tkc,tc->tk", pos - centre[plan_of][:, None], normal[plan_of])).max(axis=1)
    starts = np.r_[0, np.cumsum([len(pl.triangles) for pl in plans])[:-1]]
    depth = np.full(len(plans), 1e-4)
    some = np.array([len(pl.triangles) > 0 for pl in plans])
    if some.any():
        depth[some] = np.maximum(np.maximum.reduceat(off, starts[some]), 1e-4)
    key = plan_of * len(model.materials) + mats  # sorted by plan already; stable within
    idx = np.argsort(key, kind="stable")
    verts = np.concatenate([pos[idx].reshape(-1, 3), model.normals[tri[idx]].reshape(-1, 3),
                            model.uvs[tri[idx]].reshape(-1, 2)], 1).astype("f4")
    draws = []
    bounds = np.flatnonzero(np.diff(key[idx])) + 1
    for start, end in zip(np.r_[0, bounds], np.r_[bounds, len(idx)]):
        draws.append((int(plan_of[idx[start]]), int(mats[idx[start]]), int(start) * 3, int(end - start) * 3))
    return verts, draws, depth


def _bake_into(ctx, gl: GLObjects, model, plans, rects_px, size, sun, turn_leaves, progress, timings):
    bake = load_program(ctx, "plant.vert", "bake.frag")
    textures = [gl.own(upload_material_texture(ctx, m, srgb=False)) for m in model.materials]
    verts, draws, depth = bake_vertices(model, plans, bool(turn_leaves), float(turn_leaves or 1.0))
    bake_vbo = gl.own(ctx.buffer(verts.tobytes()))
    vao_bake = gl.own(ctx.vertex_array(bake, [(bake_vbo, "3f 3f 2f", "in_position", "in_normal", "in_texcoord_0")],
                                       skip_errors=True))
    # Shadows and visibility come from every triangle once, where it is in the plant.
    occluder = gl.own(Occluder(ctx, model))
    depth_tex, m_light = occluder.depth_map(sun)
    gl.own(depth_tex)
    t0 = time.perf_counter()
    vis_baker = gl.own(VisibilityBaker(ctx, model))
    timings["visibility_s"] = time.perf_counter() - t0

    light = Light(sun_dir=sun)
    depth_tex.use(1)
    set_uniforms(bake, {"texture0": 0, "sun_map": 1, "m_sun_map": m_light, "m_model": np.eye(4), **light.uniforms()})
    ctx.enable(moderngl.DEPTH_TEST)
    ctx.disable(moderngl.CULL_FACE)
    by_plan: dict[int, list] = {}
    for d in draws:
        by_plan.setdefault(d[0], []).append(d)
    images = []
    # Front: colour, normal, pre-lit and the world point of each texel. Back: the same
    # rectangles seen from behind, mirrored so that a texel holds what lies behind the
    # front's texel; only its colour is kept.
    for side in (1.0, -1.0):
        depth_tex.use(1)
        # The back keeps only its colour: outputs without an attachment are dropped, and at
        # 2048 texels a side every attachment cleared and written costs.
        atts = [gl.own(ctx.texture((size, size), 4)) for _ in range(3 if side > 0 else 1)]
        if side > 0:
            atts.append(gl.own(ctx.texture((size, size), 4, dtype="f4")))
        fbo = gl.own(ctx.framebuffer(atts, gl.own(ctx.depth_renderbuffer((size, size)))))
        fbo.use()
        fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        for i, pl in enumerate(plans):
            x, y, w, h = (int(v) for v in rects_px[i])
            c = pl.corners
            centre = c.mean(0)
            u = c[1] - c[0]
            v = c[3] - c[0]
            hu, hv = 0.5 * np.linalg.norm(u), 0.5 * np.linalg.norm(v)
            n = side * pl.normal / np.linalg.norm(pl.normal)
            reach = depth[i] * 1.05 + 1e-3
            view = look_at(centre + n * reach, centre, up=v / max(np.linalg.norm(v), 1e-12))
            ctx.viewport = (x, y, w, h)
            proj = orthographic(hu, hv, 0.0, 2 * reach)
            set_uniforms(bake, {"m_proj": proj if side > 0 else _mirrored(proj), "m_view": view, "plane_normal": n})
            for _, mi, first, count in by_plan.get(i, []):
                mat = model.materials[mi]
                textures[mi].use(0)
                set_uniforms(bake, {"is_leaf": mat.is_leaf, "specular": mat.specular, "shininess": mat.shininess,
                                    "translucency": mat.translucency})
                vao_bake.render(moderngl.TRIANGLES, vertices=count, first=first)
            if progress:
                progress("bake" if side > 0 else "bake back", i + 1, len(plans))
        # GL rows bottom-up -> image rows top-down
        for att in (atts[:3] if side > 0 else atts[:1]):
            images.append(np.frombuffer(att.read(alignment=1), np.uint8).reshape(size, size, 4)[::-1].copy())
        if side > 0:
            t0 = time.perf_counter()
            atts[3].filter = (moderngl.NEAREST, moderngl.NEAREST)
            images.append(vis_baker.encode(atts[3])[::-1].copy())
            timings["visibility_s"] += time.perf_counter() - t0
            ctx.enable(moderngl.DEPTH_TEST)
    return images


def _mirrored(proj: np.ndarray) -> np.ndarray:
    """``proj`` with screen x flipped: seen from behind, left and right swap."""
    m = proj.copy()
    m[0] *= -1.0
    return m
