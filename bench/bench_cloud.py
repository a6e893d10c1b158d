"""Billboard-cloud build + bake time and atlas memory.

    .venv/bin/python bench/bench_cloud.py [--repeat 3] [--billboards 64] [--models oak] [--methods hierarchy]
        [--variants default,planner]

For the 100k-triangle oak (and the other presets), per method: clustering +
box search (plan), GL bake, of which the baked visibility (the plant's depth
from every direction and the per-texel test), post-processing (dither,
dilation), total, atlas memory with mips. All methods run in the same process, one after the other.
``--variants``: ``default`` is the full default build, ``planner`` the same without the slab
candidates and their judging (``slab_families=()``); a method's variants alternate, repeat by
repeat, so that a loaded machine slows them alike.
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
VARIANTS = {"default": {}, "planner": {"slab_families": ()}}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--billboards", type=int, default=64)
    ap.add_argument("--models", default="oak,spruce,birch,hazel,fern")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--variants", default="default", help=f"comma-separated, of {sorted(VARIANTS)}")
    args = ap.parse_args()
    variants = args.variants.split(",")
    bad = [v for v in variants if v not in VARIANTS]
    if bad:
        ap.error(f"unknown variants {bad}; choose from {sorted(VARIANTS)}")
    ctx = create_context(window=False)
    print(f"command: {' '.join(sys.argv)}\nrenderer: {describe(ctx)}\n")
    build_cloud(generate("fern"), ctx=ctx, n_billboards=4)  # compile shaders once
    print("| model | triangles | method | variant | plan | billboards | plan s | bake s | of which visibility s "
          "| post s | total s (median) | atlas MB |")
    print("|---|---:|---|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for name in args.models.split(","):
        m = generate(name)
        for method in args.methods.split(","):
            runs = {v: ([], []) for v in variants}
            for _ in range(args.repeat):
                for v in variants:
                    t = time.perf_counter()
                    cloud = build_cloud(m, ctx=ctx, method=method, n_billboards=args.billboards, **VARIANTS[v])
                    runs[v][0].append(time.perf_counter() - t)
                    runs[v][1].append(cloud)
            for v, (totals, clouds) in runs.items():
                # the timings of the run whose total is the median
                last = clouds[totals.index(sorted(totals)[len(totals) // 2])]
                tm = last.timings
                print(f"| {name} | {m.n_triangles:,} | {method} | {v} | {last.meta.get('selected', 'planner')} | "
                      f"{last.n_billboards} | {tm['plan_s']:.2f} | {tm['bake_s']:.2f} | {tm['visibility_s']:.2f} | "
                      f"{tm['post_s']:.2f} | {statistics.median(totals):.2f} | {last.atlas_bytes() / 2**20:.1f} |",
                      flush=True)


if __name__ == "__main__":
    main()
