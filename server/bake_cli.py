"""``cloudforest-bake``: build, bake and inspect plant assets from the command line."""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np


def _plant_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("plant", help="species preset (oak, spruce, birch, hazel, fern) or a model file (.obj/.gltf/.glb/.npz)")
    p.add_argument("--seed", type=int, default=0, help="generator seed for presets (default 0)")
    p.add_argument("--detail", type=float, default=1.0, help="generator detail, 0.05..4 (default 1)")
    p.add_argument("--up", choices=("x", "y", "z"), default="y", help="the file's up axis (default y, glTF convention)")
    p.add_argument("--scale", type=float, default=1.0, help="multiply the file's units to get metres")


def cmd_plant(args) -> int:
    """``plant``: a preset or model file as a model file, PNG views and triangle counts."""
    from PIL import Image

    from shared.plant.sources import load_plant
    from shared.render.reference import composite, render_views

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


class _Progress:
    """tqdm bars per stage, for ``build_cloud(progress=...)``."""

    def __init__(self):
        from tqdm import tqdm
        self._tqdm, self._bars = tqdm, {}

    def __call__(self, stage: str, done: int, total: int) -> None:
        bar = self._bars.get(stage)
        if bar is None:
            bar = self._bars[stage] = self._tqdm(total=total, desc=stage, unit="billboard" if stage.startswith("bake") else "step",
                                                 leave=False)
        bar.n = done
        bar.refresh()
        if done >= total:
            bar.close()


def _labelled(columns: list[tuple[str, np.ndarray]]):
    """(H + 18, sum W, 3) uint8: the pictures side by side, each with its label above it."""
    from PIL import Image, ImageDraw

    row = np.hstack([img for _, img in columns])
    canvas = Image.new("RGB", (row.shape[1], row.shape[0] + 18), (255, 255, 255))
    canvas.paste(Image.fromarray(row), (0, 18))
    draw = ImageDraw.Draw(canvas)
    x = 0
    for label, img in columns:
        draw.text((x + 4, 3), label, fill=(0, 0, 0))
        x += img.shape[1]
    return np.asarray(canvas)


class _FreshFolder:
    """An output folder that is removed again if the command fails before writing into it
    (or while it holds only what the command wrote): a failed bake leaves no empty folder."""

    def __init__(self, path: Path):
        self.path = path
        self.created = not path.exists()

    def __enter__(self) -> Path:
        self.path.mkdir(parents=True, exist_ok=True)
        return self.path

    def __exit__(self, exc_type, *rest) -> None:
        if exc_type is not None and self.created and self.path.is_dir():
            import shutil
            shutil.rmtree(self.path, ignore_errors=True)


def cmd_cloud(args) -> int:
    """``cloud``: bake a plant's billboard cloud; write the asset, GLB, atlas PNGs, previews and quality numbers."""
    from PIL import Image

    from server.bake.cloud_baker import build_cloud
    from server.metric import AlbedoMetric
    from shared.gl.context import create_context
    from shared.plant.sources import load_plant
    from tqdm import tqdm

    if args.billboards < 1:
        raise ValueError(f"--billboards {args.billboards} must be at least 1")
    if args.views < 0:
        raise ValueError(f"--views {args.views} must be 0 (no quality numbers) or more")
    model = load_plant(args.plant, seed=args.seed, detail=args.detail, up=args.up, scale=args.scale)
    with _FreshFolder(Path(args.out)) as out:
        ctx = create_context(window=False)
        t0 = time.perf_counter()
        cloud = build_cloud(model, ctx=ctx, progress=_Progress(), method=args.method, n_billboards=args.billboards,
                            atlas_size=args.atlas, random_state=args.seed)
        t_build = time.perf_counter() - t0
        stem = model.name if args.plant == model.name else Path(args.plant).stem
        asset = cloud.save(out / f"{stem}_{args.method}_{args.billboards}.cloud.npz")
        glb = out / f"{stem}_{args.method}_{args.billboards}.glb"
        glb.write_bytes(cloud.to_glb())
        Image.fromarray(cloud.color).save(out / f"{stem}_atlas_color.png")
        Image.fromarray(cloud.back).save(out / f"{stem}_atlas_back.png")
        Image.fromarray(cloud.normal[..., :3]).save(out / f"{stem}_atlas_normal.png")
        Image.fromarray(cloud.visibility[..., :3]).save(out / f"{stem}_atlas_visibility.png")
        print(f"{stem}: {cloud.n_billboards} billboards ({cloud.meta.get('n_clusters')} clusters, method {args.method}), "
              f"atlas {cloud.atlas_size[0]}x{cloud.atlas_size[1]} ({cloud.meta['atlas_fill']:.0%} of texels used), "
              f"built in {t_build:.2f} s")
        if "candidates" in cloud.meta:  # which plan the picture chose, and what each scored
            print("plan kept: " + cloud.meta["selected"] + " (" + ", ".join(
                f"{name} IoU {c['iou']:.3f}" for name, c in cloud.meta["candidates"].items()) + " over the selection views)")
        metrics = None
        if args.views:
            with tqdm(total=2, desc="quality", unit="pass", leave=False) as bar:
                bar.set_postfix_str(f"geometry, {args.views} views")
                metric = AlbedoMetric(ctx, model, n_views=args.views)
                bar.update(1)
                bar.set_postfix_str(f"cloud, {args.views} views")
                renders = metric.render_cloud(cloud)
                metrics = metric.score(cloud, renders=renders)
                bar.update(1)
            rows = []
            top = int(np.argmax(metric.directions[:, 1]))
            for label, view in (("side", int(np.argmin(np.abs(metric.directions[:, 1])))), ("top", top),
                                ("worst", metrics["worst_view"])):
                ref, img = metric.reference[view], renders[view]
                rows.append(_labelled([(f"geometry ({label} view {view})", metric.picture(ref)),
                                       ("billboard cloud", metric.picture(img)),
                                       ("difference: red geometry only, blue cloud only", metric.difference(ref, img))]))
            Image.fromarray(np.vstack(rows)).save(out / f"{stem}_preview.png")
            print(f"quality over {args.views} views (unlit albedo, 4x4 supersampled): IoU {metrics['iou']:.3f}, "
                  f"SSIM {metrics['ssim']:.3f}, RMSE {metrics['rmse']:.3f}, colour diff {metrics['color_diff']:.1f}; "
                  f"floor IoU {metric.floor['iou']:.3f}, SSIM {metric.floor['ssim']:.3f}")
        (out / f"{stem}_metrics.json").write_text(json.dumps({"meta": cloud.meta, "metrics": metrics}, indent=2))
        print(f"asset {asset} (id {cloud.id}), GLB {glb}, previews in {out}/")
    return 0


def cmd_world(args) -> int:
    """``world``: a world's plant counts per species, density map and shaded relief."""
    from server.cli_args import parse_region
    from server.world_report import report
    region = parse_region(args.region)
    if region is not None and not (region[0] < region[2] and region[1] < region[3]):
        raise ValueError(f"--region {args.region!r} must be x0,z0,x1,z1 with x0 < x1 and z0 < z1")
    r = report(args.world, Path(args.out), region, args.pixel)
    w = r["world"]
    extent = "unbounded" if w.extent is None else " x ".join(f"{w.extent[i + 2] - w.extent[i]:g} m" for i in (0, 1))
    print(f"world {w.name}  id {w.id}  extent {extent}  tile {w.tile_size:g} m  seed {w.seed}")
    print(f"region {r['region']}: {r['tiles']} tiles, {r['total']:,} plants "
          f"(counted in {r['seconds']:.1f} s, positions not kept); terrain {r['height_range'][0]:.1f}..{r['height_range'][1]:.1f} m")
    for name, n in r["species"].items():
        print(f"  {name:8s} {n:>10,}")
    print(f"density map and shaded relief in {Path(args.out).resolve()}/")
    return 0


def cmd_evaluate(args) -> int:
    """``evaluate``: the quality report of :mod:`server.quality_report`."""
    from server.quality_report import run_report
    return run_report(args)


def main(argv=None) -> int:
    """Entry point of ``cloudforest-bake``; returns the exit status (2 on bad input)."""
    from server.quality_report import QUICK
    from shared.cloud.billboards import METHODS
    from shared.cloud.params import DEFAULTS
    QUICK_HELP = ', '.join(f'{k} {v}' for k, v in QUICK.items())
    parser = argparse.ArgumentParser(prog="cloudforest-bake", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("plant", help="write a plant's model file and PNG views, print its counts")
    _plant_args(p)
    p.add_argument("--out", default="out/plant", help="output folder (default out/plant)")
    p.add_argument("--size", type=int, default=512, help="view size in pixels (default 512)")
    p.set_defaults(func=cmd_plant)

    p = sub.add_parser("cloud", help="build and bake a billboard cloud: asset, GLB, atlas and preview PNGs")
    _plant_args(p)
    p.add_argument("--method", default=DEFAULTS["method"], choices=METHODS)
    p.add_argument("--billboards", type=int, default=DEFAULTS["n_billboards"],
                   help=f"billboard budget (default {DEFAULTS['n_billboards']})")
    p.add_argument("--atlas", type=int, default=DEFAULTS["atlas_size"],
                   help="largest atlas side in texels, a power of two; it shrinks to what the budget needs "
                        f"(default {DEFAULTS['atlas_size']})")
    p.add_argument("--views", type=int, default=16, help="views for the quality numbers, 0 for none (default 16)")
    p.add_argument("--out", default="out/cloud")
    p.set_defaults(func=cmd_cloud)

    p = sub.add_parser("world", help="a world's id, extent, tile and plant counts; density map and relief PNGs")
    p.add_argument("world", help="built-in world name or id, or a .json/.toml world file")
    p.add_argument("--region", default=None, help="x0,z0,x1,z1 metres (default: the extent; 1 km^2 for unbounded)")
    p.add_argument("--pixel", type=float, default=1.0, help="metres per pixel of the pictures (default 1)")
    p.add_argument("--out", default="out/world")
    p.set_defaults(func=cmd_world)

    p = sub.add_parser("evaluate", help="quality report: billboard clouds against geometry, per method and budget")
    p.add_argument("--models", default=None,
                   help="comma-separated presets, model names in --models-dir or files, or 'all' (default all)")
    p.add_argument("--models-dir", default=None, help="folder of model files for 'all' (default ../shared/models)")
    p.add_argument("--methods", default=None, help="default hierarchy,kmeans,isodata,decoret (the baseline always runs)")
    p.add_argument("--budgets", default=None, help="billboard budgets (default 8,16,32,64,128,256)")
    p.add_argument("--views", type=int, default=None, help="views per model (default 32)")
    p.add_argument("--span", type=int, default=256, help="picture size in pixels (default 256)")
    p.add_argument("--quick", action="store_true",
                   help=f"a quick run: {QUICK_HELP} unless given")
    p.add_argument("--file-scale", "--ez-scale", type=float, default=0.2,
                   help="scale for model files (ez-tree units are not metres; default 0.2)")
    p.add_argument("--out", default="out/quality")
    p.set_defaults(func=cmd_evaluate)
    from server.cli_args import glue_negative_values
    args = parser.parse_args(glue_negative_values(list(sys.argv[1:] if argv is None else argv)))
    try:
        return args.func(args)
    except (ValueError, OSError) as err:
        print(f"cloudforest-bake: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
