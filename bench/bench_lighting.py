"""Lighting benchmarks: the lit quality of clouds with and without baked visibility,
and normal textures against colour-only and pre-lit billboards.

    .venv/bin/python bench/bench_lighting.py [--quick] [--views 32] [--budget 64] [--picture PNG]
    .venv/bin/python bench/bench_lighting.py --modes [--views 16] [--budget 64]
    .venv/bin/python bench/bench_lighting.py --backlit PNG

Lit quality (the default): per model (the generated presets, and the models in
../shared/models when present), the cloud at the budget against its geometry
lit the same way: the geometry's sun visibility from a shadow map of the plant
(the exact shadow), its sky visibility from its per-vertex bake; the cloud's
both from its baked visibility atlas, and the same cloud without that atlas
beside it. The standard metric's views, renders and numbers
(:mod:`server.metric`: SSIM over the frame on mid-grey, mean colour error in
0..255 levels where both cover), 32 views x 3 suns, the last a low sun that is
behind the plant for half the views. ``--quick``: 8 views, two models.

``--backlit``: a picture of the oak against a low sun, as the viewer draws it
(per-vertex visibility): translucent leaves | the same with no translucency |
its cloud.

``--modes``: the older comparison of lighting modes (RMSE of the shading where
both show the plant, under three suns; lower is better).
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from server.bake.cloud_baker import build_cloud
from server.evaluate import Evaluator
from server.metric import SUPERSAMPLE, compare, composite, downsample, metric_directions
from shared.gl.context import create_context, describe
from shared.gl.target import OffscreenTarget
from shared.plant.sources import load_plant
from shared.render.camera import Camera
from shared.render.lighting import Light, sun_direction
from shared.render.passes.billboards import BillboardPass
from shared.render.passes.geometry import GeometryPass
from shared.render.visibility import Occluder

MODELS_DIR = Path(__file__).resolve().parents[2] / "shared" / "models"
PRESETS = ("oak", "spruce", "birch", "hazel", "fern")
# (azimuth, elevation): a high sun, a middle one, and a low one
SUNS = ((35.0, 60.0), (155.0, 35.0), (275.0, 8.0))


def models(quick: bool) -> list[str]:
    if quick:
        return ["oak", "birch"]
    found = sorted(str(p) for p in MODELS_DIR.glob("*/*.obj")) if MODELS_DIR.is_dir() else []
    return list(PRESETS) + found


def lit_cameras(bounds, n_views: int) -> list[Camera]:
    """Orthographic cameras as :class:`server.metric.AlbedoMetric` frames its views."""
    lo, hi = np.asarray(bounds, np.float64)
    c = 0.5 * (lo + hi)
    r = 0.5 * float(np.linalg.norm(hi - lo)) * 1.02 + 1e-6
    return [Camera(position=c + d * 2 * r, target=c, up=(0.0, 0.0, -1.0) if abs(d[1]) > 0.99 else (0.0, 1.0, 0.0),
                   near=r * 0.5, far=r * 3.5, ortho_height=r) for d in metric_directions(n_views)]


def lit_quality(ctx, model, cloud, n_views: int, size: int = 256, keep: tuple | None = None) -> dict:
    """{'vis': rows, 'novis': rows} of :func:`server.metric.compare` per (sun, view); ``keep``
    (sun, view): also the three supersampled renders of that one, under 'renders'."""
    novis = dataclasses.replace(cloud, visibility=None)
    cams = lit_cameras(model.bounds(), n_views)
    geo, bp, occ = GeometryPass(ctx), BillboardPass(ctx), Occluder(ctx, model)
    out = {"vis": [], "novis": [], "sun": []}
    try:
        g = geo.upload(model)
        gpu = {"vis": bp.upload(cloud), "novis": bp.upload(novis)}
        with OffscreenTarget(ctx, (size * SUPERSAMPLE,) * 2, samples=0) as target:
            for si, (az, el) in enumerate(SUNS):
                light = Light(sun_dir=sun_direction(az, el))
                depth, m_sun = occ.depth_map(light.sun_dir)
                try:
                    for ci, cam in enumerate(cams):
                        target.use()
                        geo.draw(g, cam, light, 1.0, sun_map=(depth, m_sun))
                        ref = target.read()
                        imgs = {}
                        for key in ("vis", "novis"):
                            target.use()
                            bp.draw(gpu[key], cam, light, 1.0)
                            imgs[key] = target.read()
                            out[key].append(compare(ref, imgs[key]))
                        out["sun"].append(si)
                        if keep == (si, ci):
                            out["renders"] = (ref, imgs["vis"], imgs["novis"])
                finally:
                    depth.release()
    finally:
        occ.release()
        bp.release_all()
        geo.release_all()
    return out


def run_lit(args, ctx) -> None:
    print("| model | SSIM with visibility | without | colour error with | without | low sun SSIM with | without |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    ssim_all, better = [], []
    for name in models(args.quick):
        m = load_plant(name, scale=0.2 if name.endswith(".obj") else 1.0)
        cloud = build_cloud(m, ctx=ctx, n_billboards=args.budget)
        # the picture: the low sun, the first view that looks toward it
        keep = (len(SUNS) - 1, _toward_sun(m, args.views)) if args.picture and name == "oak" else None
        q = lit_quality(ctx, m, cloud, args.views, keep=keep)
        low = np.array(q["sun"]) == len(SUNS) - 1
        s = {k: np.array([r["ssim"] for r in q[k]]) for k in ("vis", "novis")}
        e = {k: np.mean([r["color_diff"] for r in q[k]]) for k in ("vis", "novis")}
        ssim_all.append(s["vis"].mean())
        better.append(s["vis"].mean() > s["novis"].mean())
        print(f"| {Path(name).stem} | {s['vis'].mean():.3f} | {s['novis'].mean():.3f} | {e['vis']:.1f} | "
              f"{e['novis']:.1f} | {s['vis'][low].mean():.3f} | {s['novis'][low].mean():.3f} |")
        if "renders" in q:
            from PIL import Image
            pics = [(composite(*downsample(img)) * 255.0 + 0.5).astype(np.uint8) for img in q["renders"]]
            Image.fromarray(np.hstack(pics)).save(args.picture)
    print(f"\nmean lit SSIM with visibility {np.mean(ssim_all):.3f}; better than without on "
          f"{sum(better)} of {len(better)} models")


def _toward_sun(model, n_views: int) -> int:
    """The view whose eye looks most nearly into the low sun (the plant against the light)."""
    d = metric_directions(n_views)
    return int(np.argmin(d @ sun_direction(*SUNS[-1])))


def backlit_picture(ctx, path: str, budget: int, size: int = 384) -> None:
    """The oak between the eye and a low sun: translucent leaves | none | its cloud."""
    from PIL import Image

    from shared.render.reference import composite as over_sky

    m = load_plant("oak")
    opaque = dataclasses.replace(m, materials=tuple(dataclasses.replace(mat, translucency=0.0) for mat in m.materials))
    light = Light(sun_dir=sun_direction(90.0, 12.0))
    lo, hi = m.bounds()
    c = 0.5 * (lo + hi)
    r = 0.5 * float(np.linalg.norm(hi - lo))
    # the eye on the far side from the sun, a little below the crown's middle, looking up at it
    cam = Camera(position=c - light.sun_dir * 2.6 * r * np.array([1.0, -0.2, 1.0]), target=c, fov=40.0,
                 near=0.3 * r, far=6 * r)
    cloud = build_cloud(m, ctx=ctx, n_billboards=budget)
    geo, bp = GeometryPass(ctx), BillboardPass(ctx)
    pics = []
    try:
        uploads = [(geo, geo.upload(m)), (geo, geo.upload(opaque)), (bp, bp.upload(cloud))]
        with OffscreenTarget(ctx, (size, size)) as target:
            for drawer, gpu in uploads:
                target.use()
                drawer.draw(gpu, cam, light, 1.0)
                pics.append(over_sky(target.read(), background=(215, 200, 170)))
    finally:
        geo.release_all()
        bp.release_all()
    Image.fromarray(np.hstack(pics)).save(path)
    print(f"backlit picture: {path}")


def run_modes(args, ctx) -> None:
    print("| model | shading RMSE: normal texture | colour only | pre-lit | tone error: normal texture | colour only | pre-lit |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    ratios = []
    for name in models(False):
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


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="8 views, two models")
    ap.add_argument("--views", type=int, default=None, help="views per sun (32; 8 with --quick; 16 with --modes)")
    ap.add_argument("--budget", type=int, default=64)
    ap.add_argument("--picture", default=None, help="PNG: geometry | cloud with visibility | without (oak, low sun)")
    ap.add_argument("--modes", action="store_true", help="the comparison of lighting modes instead")
    ap.add_argument("--backlit", default=None, help="PNG: the oak against a low sun, with and without translucency")
    args = ap.parse_args()
    if args.views is None:
        args.views = 16 if args.modes else (8 if args.quick else 32)
    ctx = create_context(window=False)
    print(f"command: {' '.join(sys.argv)}\nrenderer: {describe(ctx)}\n")
    if args.backlit:
        backlit_picture(ctx, args.backlit, args.budget)
    else:
        (run_modes if args.modes else run_lit)(args, ctx)


if __name__ == "__main__":
    main()
