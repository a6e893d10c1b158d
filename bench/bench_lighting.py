"""Normal textures against colour-only and pre-lit billboards under a moving light.

    .venv/bin/python bench/bench_lighting.py [--views 16] [--budget 64]

Per model: the hierarchy cloud at the budget, rendered with each lighting mode
against the geometry under three suns (the pre-lit atlas is baked for the
first). RMSE over the pixels where both show the plant isolates the shading
from silhouette differences. Lower is better.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from server.bake.cloud_baker import build_cloud
from server.evaluate import Evaluator
from shared.gl.context import create_context, describe
from shared.plant.sources import load_plant

EZ = Path(__file__).resolve().parents[2] / "shared" / "models" / "ez-tree"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--views", type=int, default=16)
    ap.add_argument("--budget", type=int, default=64)
    args = ap.parse_args()
    ctx = create_context(window=False)
    print(f"command: {' '.join(sys.argv)}\nrenderer: {describe(ctx)}\n")
    models = ["oak", "spruce", "birch", "hazel", "fern"] + ([str(p) for p in sorted(EZ.glob("*.obj"))] if EZ.is_dir() else [])
    print("| model | shading RMSE: normal texture | colour only | pre-lit | tone error: normal texture | colour only | pre-lit |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    ratios = []
    for name in models:
        m = load_plant(name, scale=0.2 if name.endswith(".obj") else 1.0)
        ev = Evaluator(ctx, m, n_views=args.views)
        cloud = build_cloud(m, ctx=ctx, n_billboards=args.budget)
        q = ev.evaluate(cloud, comparison_views=args.views)
        n, c, p = (q[k]["rmse_shading"] for k in ("normal", "color", "prelit"))
        tn, tc, tp = (q[k]["tone_error"] for k in ("normal", "color", "prelit"))
        ratios.append((n / c, tn / tc))
        print(f"| {Path(name).stem} | {n:.4f} | {c:.4f} | {p:.4f} | {tn:.4f} | {tc:.4f} | {tp:.4f} |")
        ev.release()
    r = np.array(ratios)
    print(f"\nmean ratio normal / colour-only: shading RMSE {r[:, 0].mean():.3f}, tone error {r[:, 1].mean():.3f} "
          "(below 1: normal textures closer to the geometry)")


if __name__ == "__main__":
    main()
