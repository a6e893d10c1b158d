"""Where a default cloud's IoU goes: the plant's geometry changed one step at a time toward the cloud.

    .venv/bin/python bench/cloud_losses.py [--models birch,aspen_medium,oak,hazel] [--billboards 64] [--views 16]

Per model, the standard metric's soft IoU (``server.metric``, ``--views`` views, 256 px,
4 x 4 samples) of the geometry against itself after each step the bake takes, on the plan a
default build keeps (``server.bake.cloud_baker.plan_cloud``):

1. every leaf turned, where it is, to face the nearest of the 7 slab directions
   (``shared.cloud.slabs.FAMILIES["axes_diagonals"]``): what the orientations alone cost;
2. every leaf turned to face the plane it is baked on, where it is (``moved_geometry``);
3. and grown by the default ``leaf_grow``;
4. and the leaves moved along their plane's normal onto it;
5. and the bark moved onto its planes: all of the moved geometry, what the plan's choice judges;
6. the baked cloud itself (its atlas, at the texels the build gives it).

The steps differ from one to the next in one thing, so each difference is what that thing
costs. The floor (the geometry a quarter pixel off) is printed beside them.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from server.bake.cloud_baker import build_cloud, plan_cloud
from server.bake.select import moved_geometry
from server.metric import AlbedoMetric, compare_coverage
from server.quality_report import MODELS_DIR, _models
from shared.cloud.params import build_params
from shared.cloud.planes import leaf_groups, turn_onto_planes
from shared.cloud.slabs import family_directions
from shared.gl.context import create_context, describe

STEPS = ("nearest direction", "turned to its plane", "grown", "leaves onto planes", "bark onto planes", "baked cloud")


def _iou(metric: AlbedoMetric, model, verts: np.ndarray, per_material: list) -> float:
    imgs = metric.render_mesh(verts, per_material, model.materials)
    return float(np.mean([compare_coverage(r, i) for r, i in zip(metric.reference, imgs)]))


def nearest_direction(model) -> tuple[np.ndarray, list]:
    """The plant with every leaf turned about its centre to face the nearest slab direction:
    ((3T, 8) unindexed vertices, one index array per material)."""
    tri = model.triangles
    pos = model.positions[tri].astype(np.float64)
    leaf = np.array([m.is_leaf for m in model.materials])[model.material]
    if leaf.any():
        v = pos[leaf]
        pieces = leaf_groups(tri[leaf], len(model.positions))
        area_n = 0.5 * np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        piece_n = np.zeros((pieces.max() + 1, 3))
        np.add.at(piece_n, pieces, area_n)
        dirs = family_directions("axes_diagonals")
        best = np.argmax(np.abs(piece_n @ dirs.T), axis=1)  # least tilt: the largest |cos|
        pos[leaf] = turn_onto_planes(v, pieces, dirs[best][pieces])
    verts = np.concatenate([pos.reshape(-1, 3), model.normals[tri].reshape(-1, 3), model.uvs[tri].reshape(-1, 2)], 1)
    idx = np.arange(3 * len(tri)).reshape(-1, 3)
    return verts.astype("f4"), [idx[model.material == mi] for mi in range(len(model.materials))]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="birch,aspen_medium,oak,hazel", help="names, or all")
    ap.add_argument("--models-dir", default=str(MODELS_DIR))
    ap.add_argument("--billboards", type=int, default=64)
    ap.add_argument("--views", type=int, default=16)
    args = ap.parse_args()
    ctx = create_context(window=False)
    p = build_params(n_billboards=args.billboards)
    print(f"command: {' '.join(sys.argv)}\nrenderer: {describe(ctx)}\n", flush=True)
    print("| model | plan | floor | " + " | ".join(STEPS) + " |", flush=True)
    print("|---|---|" + "---:|" * (len(STEPS) + 1), flush=True)
    rows = []
    for name, model in _models(args.models, Path(args.models_dir), 0.2):
        t0 = time.perf_counter()
        metric = AlbedoMetric(ctx, model, n_views=args.views)
        plans, info, _ = plan_cloud(model, p, ctx)
        g = p["leaf_grow"]
        row = [_iou(metric, model, *nearest_direction(model)),
               _iou(metric, model, *moved_geometry(model, plans, True, 1.0, onto_planes=False)),
               _iou(metric, model, *moved_geometry(model, plans, True, g, onto_planes=False)),
               _iou(metric, model, *moved_geometry(model, plans, True, g, onto_planes=("leaf",))),
               _iou(metric, model, *moved_geometry(model, plans, True, g, onto_planes=True)),
               metric.score(build_cloud(model, ctx=ctx, n_billboards=args.billboards))["iou"]]
        rows.append(row)
        print(f"| {name} | {info.get('selected', 'planner')} | {metric.floor['iou']:.3f} | "
              + " | ".join(f"{x:.3f}" for x in row) + f" |   ({time.perf_counter() - t0:.0f} s)", flush=True)
    if len(rows) > 1:
        print("| mean | | | " + " | ".join(f"{x:.3f}" for x in np.mean(rows, 0)) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
