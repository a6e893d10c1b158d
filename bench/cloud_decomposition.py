"""Where a cloud's IoU goes: the same plans drawn as geometry, step by step.

    .venv/bin/python bench/cloud_decomposition.py [--models birch,aspen_medium,oak] [--views 16]

For each model, the default cloud (shared.cloud.params) and its own plans, scored with
the metric of server.metric against the geometry:

- floor: the geometry a quarter pixel off;
- turned: every leaf turned to face its plane as the bake turns it, left at its depth, not grown;
- turned + grown: the same with the bake's leaf growth;
- moved: turned, grown and moved onto its plane (what the bake sees, before the atlas);
- cloud: the baked cloud (the atlas's texels and alpha added).

The steps between the columns are what turning, depth and the atlas each cost.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from server.bake.cloud_baker import bake_vertices, build_cloud
from server.bake.gl_objects import GLObjects
from server.metric import SUPERSAMPLE, AlbedoMetric, compare, mean_rows
from server.quality_report import MODELS_DIR, _models
from shared.cloud.billboards import plan_billboards
from shared.cloud.params import build_params
from shared.gl.context import create_context, describe
from shared.gl.upload import upload_texture


def draw_plans(ctx, metric: AlbedoMetric, model, plans, grow: float, onto_planes: bool) -> float:
    """IoU of the plans' triangles drawn as geometry: turned (and grown), optionally moved onto their planes."""
    verts, draws, _ = bake_vertices(model, plans, True, grow)
    pos = verts[:, :3].astype(np.float64)
    if onto_planes:
        for plan, _, first, count in draws:
            pl = plans[plan]
            n = pl.normal / np.linalg.norm(pl.normal)
            seg = pos[first:first + count]
            seg -= ((seg - pl.corners.mean(0)) @ n)[:, None] * n[None]
    verts[:, :3] = pos
    px = metric.size * SUPERSAMPLE
    with GLObjects() as gl:
        fbo = metric._target(gl, px)
        vbo = gl.own(ctx.buffer(verts.astype("f4").tobytes()))
        parts = []
        for mi, mat in enumerate(model.materials):
            spans = [(first, count) for _, m, first, count in draws if m == mi]
            if not spans:
                continue
            idx = np.concatenate([np.arange(f, f + c) for f, c in spans]).astype("u4")
            vao = gl.own(ctx.vertex_array(metric._geo, [(vbo, "3f 3f 2f", "in_position", "in_normal", "in_texcoord_0")],
                                          gl.own(ctx.buffer(idx.tobytes())), skip_errors=True))
            tex = gl.own(upload_texture(ctx, mat.texture, repeat=not mat.is_leaf, alpha_cutoff=0.5 if mat.is_leaf else None))
            parts.append((vao, tex, 0.5 if mat.is_leaf else 0.0))
        imgs = [metric._render(fbo, px, metric._geo, parts, d) for d in metric.directions]
    return mean_rows([compare(r, i) for r, i in zip(metric.reference, imgs)])["iou"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="birch,aspen_medium,oak")
    ap.add_argument("--models-dir", default=str(MODELS_DIR))
    ap.add_argument("--views", type=int, default=16)
    ap.add_argument("--billboards", type=int, default=None, help="budget (default: the default cloud's)")
    args = ap.parse_args()
    ctx = create_context(window=False)
    p = build_params(n_billboards=args.billboards)
    print(f"command: {' '.join(sys.argv)}\nrenderer: {describe(ctx)}\n", flush=True)
    print("| model | floor | turned | turned + grown | moved onto planes | cloud |\n|---|---:|---:|---:|---:|---:|", flush=True)
    for name, model in _models(args.models, Path(args.models_dir), 0.2):
        metric = AlbedoMetric(ctx, model, n_views=args.views)
        cloud = build_cloud(model, ctx=ctx, n_billboards=p["n_billboards"])
        lo, hi = model.bounds()
        target = p["texels_across"] / float(np.linalg.norm(hi - lo))
        plans, _ = plan_billboards(model, p["method"], p["n_billboards"], random_state=p["random_state"],
                                   flat_threshold=p["flat_threshold"], crossed_triangles=p["crossed_triangles"],
                                   box_method=p["box_method"], refine=p["refine"],
                                   texels=(p["atlas_size"] ** 2, target), trunk_pair_from=p["trunk_pair_from"])
        row = [metric.floor["iou"], draw_plans(ctx, metric, model, plans, 1.0, False),
               draw_plans(ctx, metric, model, plans, p["leaf_grow"], False),
               draw_plans(ctx, metric, model, plans, p["leaf_grow"], True), metric.score(cloud)["iou"]]
        print(f"| {name} | " + " | ".join(f"{v:.3f}" for v in row) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
