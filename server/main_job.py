"""The README's main job.

Today: generate every species preset of the default world, save its model and
render its four reference views to ``out/plants/``, with a summary. It grows
into "start the server, run the viewer" as those parts land.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from tqdm import tqdm


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="cloudforest-main", description=__doc__)
    ap.add_argument("--out", default="out")
    ap.add_argument("--size", type=int, default=512)
    args = ap.parse_args(argv)

    from PIL import Image

    from shared.generator import generate
    from shared.gl import create_context, describe
    from shared.reference import composite, render_views
    from shared.species import PRESETS

    out = Path(args.out) / "plants"
    out.mkdir(parents=True, exist_ok=True)
    ctx = create_context(window=False)
    summary = {"renderer": describe(ctx), "plants": {}}
    t_start = time.perf_counter()
    for name in tqdm(PRESETS, desc="plants", unit="species"):
        t0 = time.perf_counter()
        model = generate(name, seed=0)
        t_gen = time.perf_counter() - t0
        model.save(out / f"{name}.npz")
        t0 = time.perf_counter()
        views = render_views(model, size=args.size, ctx=ctx)
        t_render = time.perf_counter() - t0
        for view, img in views.items():
            Image.fromarray(composite(img)).save(out / f"{name}_{view}.png")
        summary["plants"][name] = {**model.counts(), "generate_s": round(t_gen, 3), "render_s": round(t_render, 3)}
    summary["total_s"] = round(time.perf_counter() - t_start, 2)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    for name, s in summary["plants"].items():
        print(f"  {name:8s} {s['triangles']:>8,} triangles  {s['branches']:>5} branches  "
              f"generated in {s['generate_s']:.2f} s")
    print(f"pictures and summary in {out.resolve()}/ ({summary['renderer']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
