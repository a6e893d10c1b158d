"""Billboard-cloud build + bake time and atlas memory.

    .venv/bin/python bench/bench_cloud.py [--repeat 3] [--billboards 64] [--models oak] [--methods hierarchy]

For the 100k-triangle oak (and the other presets), per method: clustering +
box search (plan), GL bake, of which the baked visibility (the plant's depth
from every direction and the per-texel test), post-processing (dither,
dilation), total, atlas memory with mips. All methods run in the same process, one after the other.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time

from server.bake.cloud_baker import build_cloud
from shared.plant.generator import generate
from shared.gl.context import create_context, describe

METHODS = ("hierarchy", "kmeans", "isodata", "decoret", "crossed2", "baseline")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--billboards", type=int, default=64)
    ap.add_argument("--models", default="oak,spruce,birch,hazel,fern")
    ap.add_argument("--methods", default=",".join(METHODS))
    args = ap.parse_args()
    ctx = create_context(window=False)
    print(f"command: {' '.join(sys.argv)}\nrenderer: {describe(ctx)}\n")
    build_cloud(generate("fern"), ctx=ctx, n_billboards=4)  # compile shaders once
    print("| model | triangles | method | billboards | plan s | bake s | of which visibility s | post s | total s (median) | atlas MB |")
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|")
    for name in args.models.split(","):
        m = generate(name)
        for method in args.methods.split(","):
            totals, last = [], None
            for _ in range(args.repeat):
                t = time.perf_counter()
                last = build_cloud(m, ctx=ctx, method=method, n_billboards=args.billboards)
                totals.append(time.perf_counter() - t)
            tm = last.timings
            print(f"| {name} | {m.n_triangles:,} | {method} | {last.n_billboards} | {tm['plan_s']:.2f} | "
                  f"{tm['bake_s']:.2f} | {tm['visibility_s']:.2f} | {tm['post_s']:.2f} | {statistics.median(totals):.2f} | "
                  f"{last.atlas_bytes() / 2**20:.1f} |")


if __name__ == "__main__":
    main()
