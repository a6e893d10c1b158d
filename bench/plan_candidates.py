"""How the plan is chosen: every candidate's score on the selection views against the full metric.

    .venv/bin/python bench/plan_candidates.py [--models all] [--billboards 64] [--out docs/img/quality]

Per model, for each candidate plan of the default cloud (the planner's clusters, and the
plant on each slab family set: server.bake.cloud_baker.candidate_plans, server.bake.select):
its IoU on the selection views (6 to 16 views by the plant's size, coverage per pixel,
what the build sees) and on the full metric (32 views, 256 px, 4 x 4 supersampled), both
of the candidate's triangles moved onto their planes as the bake has them; then which one
the build kept, and the full metric of the baked clouds with the selection (default) and
without it (``slab_families=()``: the planner alone, the earlier default). With ``--out``,
a picture of the model that gained most, its worst view: geometry | planner-alone cloud |
kept cloud, and below their differences (red: only the geometry covers, blue: only the cloud).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from PIL import Image

from server.bake.cloud_baker import build_cloud, candidate_plans
from server.bake.select import CoverageViews, moved_geometry, plan_iou
from server.metric import AlbedoMetric, compare_coverage
from server.quality_report import MODELS_DIR, _models
from shared.cloud.params import build_params
from shared.gl.context import create_context, describe


def full_iou(metric: AlbedoMetric, model, plans, grow: float) -> float:
    verts, per_material = moved_geometry(model, plans, True, grow)
    imgs = metric.render_mesh(verts, per_material, model.materials)
    return float(np.mean([compare_coverage(r, i) for r, i in zip(metric.reference, imgs)]))


def _first_model(args):
    return next(iter(_models(args.models, Path(args.models_dir), 0.2)))[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="all")
    ap.add_argument("--models-dir", default=str(MODELS_DIR))
    ap.add_argument("--billboards", type=int, default=64)
    ap.add_argument("--views", type=int, default=32, help="views of the full metric")
    ap.add_argument("--out", default=None, help="folder for the picture (none: no picture)")
    args = ap.parse_args()
    ctx = create_context(window=False)
    p = build_params(n_billboards=args.billboards)
    print(f"command: {' '.join(sys.argv)}\nrenderer: {describe(ctx)}\n", flush=True)
    names = [n for n, _, _ in candidate_plans(_first_model(args), p)[0]]
    print("| model | " + " | ".join(f"{n} selection / full" for n in names)
          + " | kept | cloud IoU, planner alone | cloud IoU, kept |", flush=True)
    print("|---|" + "---:|" * len(names) + "---|---:|---:|", flush=True)
    best = None
    for name, model in _models(args.models, Path(args.models_dir), 0.2):
        metric = AlbedoMetric(ctx, model, n_views=args.views)
        views = CoverageViews(ctx, model)
        cands = [plans for _, plans, _ in candidate_plans(model, p)[0]]
        cells = [f"{plan_iou(views, model, c, True, p['leaf_grow']):.3f} / {full_iou(metric, model, c, p['leaf_grow']):.3f}"
                 for c in cands]
        views.close()
        plain = build_cloud(model, ctx=ctx, n_billboards=args.billboards, slab_families=())
        kept = build_cloud(model, ctx=ctx, n_billboards=args.billboards)
        qp, qk = metric.score(plain, per_view=True), metric.score(kept, per_view=True)
        print(f"| {name} | " + " | ".join(cells) + f" | {kept.meta.get('selected', 'planner')} | "
              f"{qp['iou']:.3f} | {qk['iou']:.3f} |", flush=True)
        gain = qk["iou"] - qp["iou"]
        if args.out and (best is None or gain > best[0]):
            best = (gain, name, metric, plain, kept, qk["worst_view"])
    if best is not None:
        _, name, metric, plain, kept, view = best
        ref = metric.reference[view]
        a, b = metric.render_cloud(plain)[view], metric.render_cloud(kept)[view]
        top = np.hstack([metric.picture(ref), metric.picture(a), metric.picture(b)])
        bottom = np.hstack([np.full_like(metric.picture(ref), 255), metric.difference(ref, a), metric.difference(ref, b)])
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        path = out / f"plan_candidates_{name}.png"
        Image.fromarray(np.vstack([top, bottom])).save(path, optimize=True)
        print(f"\npicture: {path} ({name}, view {view}: geometry | planner alone | kept)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
