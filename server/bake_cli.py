"""``cloudforest-bake``: build, bake and inspect plant assets from the command line."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path


def _plant_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("plant", help="species preset (oak, spruce, birch, hazel, fern) or a model file (.obj/.gltf/.glb/.npz)")
    p.add_argument("--seed", type=int, default=0, help="generator seed for presets (default 0)")
    p.add_argument("--detail", type=float, default=1.0, help="generator detail, 0.05..4 (default 1)")
    p.add_argument("--up", choices=("x", "y", "z"), default="y", help="the file's up axis (default y, glTF convention)")
    p.add_argument("--scale", type=float, default=1.0, help="multiply the file's units to get metres")


def cmd_plant(args) -> int:
    from PIL import Image

    from shared.reference import composite, render_views
    from shared.sources import load_plant

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    model = load_plant(args.plant, seed=args.seed, detail=args.detail, up=args.up, scale=args.scale)
    t_load = time.perf_counter() - t0
    stem = model.name if args.plant == model.name else Path(args.plant).stem
    path = model.save(out / f"{stem}.npz")
    t0 = time.perf_counter()
    views = render_views(model, size=args.size)
    t_render = time.perf_counter() - t0
    for view, img in views.items():
        Image.fromarray(composite(img)).save(out / f"{stem}_{view}.png")
    counts = model.counts()
    (out / f"{stem}_counts.json").write_text(json.dumps(counts, indent=2))
    print(f"{stem}: {counts['triangles']:,} triangles ({counts['bark_triangles']:,} bark, "
          f"{counts['leaf_triangles']:,} leaf), {counts['vertices']:,} vertices")
    print("branches by level: " + ", ".join(f"L{i}={n}" for i, n in enumerate(counts["branches_by_level"])))
    print(f"model {path} ({path.stat().st_size / 1e6:.1f} MB), {len(views)} views in {out}/ "
          f"(load {t_load:.2f} s, render {t_render:.2f} s)")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="cloudforest-bake", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("plant", help="write a plant's model file and PNG views, print its counts")
    _plant_args(p)
    p.add_argument("--out", default="out/plant", help="output folder (default out/plant)")
    p.add_argument("--size", type=int, default=512, help="view size in pixels (default 512)")
    p.set_defaults(func=cmd_plant)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, OSError) as err:
        print(f"cloudforest-bake: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
