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

from server.bake.cloud_baker import build_cloud, plan_cloud
from server.bake.select import moved_geometry
from server.metric import AlbedoMetric, compare, mean_rows
from server.quality_report import MODELS_DIR, _models
from shared.cloud.params import build_params
from shared.gl.context import create_context, describe


def draw_plans(metric: AlbedoMetric, model, plans, grow: float, onto_planes: bool) -> float:
    """IoU of the plans' triangles drawn as geometry: turned (and grown), optionally moved onto their planes."""
    verts, per_material = moved_geometry(model, plans, True, grow, onto_planes)
    imgs = metric.render_mesh(verts, per_material, model.materials)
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
        plans, _, _ = plan_cloud(model, p, ctx)  # the plans the cloud was baked from
        row = [metric.floor["iou"], draw_plans(metric, model, plans, 1.0, False),
               draw_plans(metric, model, plans, p["leaf_grow"], False),
               draw_plans(metric, model, plans, p["leaf_grow"], True), metric.score(cloud)["iou"]]
        print(f"| {name} | " + " | ".join(f"{v:.3f}" for v in row) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
