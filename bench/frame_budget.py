"""Frame budget on a CPU rasteriser: per frame and per pass, against full geometry.

    .venv/bin/python bench/frame_budget.py [--worlds mixed-300,forest-1000,small-forest-300]
        [--sizes 1024x768,640x480] [--frames 8] [--no-reference] [--no-shadows] [--json out.json]
        [--motion 0.5] [--no-clip]

Flies each built-in world's camera path (no MSAA) and prints, per frame: wall
and CPU ms of the LOD frame, the Python part of it (scene split), quads, draw
calls, fragments rasterised per pixel (fragment shader invocations) and passed
per pixel (survived alpha and depth tests); per pass the same, as medians over
the path; and, in the same run, the full-geometry frame of the same camera
(every plant of the level-0 tiles within GEOMETRY_REACH as geometry, whatever the LOD
config makes of them, and the rest as the LOD draws it): its time and the speed-up; the LOD
frame's SSIM and mean colour error against that frame with, in addition, the far
ring's level-0 tiles up to RING_REACH drawn as their plants, each as a
16-billboard cloud (SSIM against the geometry frame alone is printed too, as "middle
only"), and the pop measure (mean absolute difference between consecutive frames, LOD
against that reference). Both references are the same for any LOD config, so runs with
different ones compare.

The sun's shadow map is cached across frames (drawn again only when the camera
leaves its snap margin or the sun moves), so the timed frame reuses the map the
warm-up frame drew; the profiled frame draws it afresh, and its "shadow" pass is
what a frame pays when the map is redrawn (printed as "shadow redraw" too; its
fragments per pixel are per screen pixel, but left out of the frame's own count).

The renderer leaves out and cuts off what the last frame's depth hides (client/row_clip.py):
by default the frame before each timed one is the same camera's, as when the viewer
stands still; ``--motion M`` draws it from M metres back along the view, as in flight
(reprojected, or nothing cut past 2 m); ``--no-clip`` draws everything whole.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from PIL import Image
from skimage.metrics import structural_similarity

from client.app import ForestClient
from client.camera_path import CameraPath
from client.local_server import LocalServer
from client.profiler import PassProfiler
from client.renderer import RenderOptions
from shared.render.camera import Camera
from shared.gl.context import create_context, describe
from shared.gl.target import OffscreenTarget
from shared.render.lighting import Light

sys.path.insert(0, str(Path(__file__).resolve().parent))
from table1 import GEOMETRY_REACH, geometry_frame, ring_plants, ring_reference, settle, with_ring  # noqa: E402


LUM = np.array([0.2126, 0.7152, 0.0722])


def timed(ctx, fn):
    """(result, wall ms, CPU ms) of ``fn`` with its GL work finished."""
    ctx.finish()
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    ctx.finish()
    return out, (time.perf_counter() - w0) * 1e3, (time.process_time() - c0) * 1e3


def fly(ctx, client, name, size, frames, reference, far, pictures=None, shadows=True, path=None, surfaces=False,
        repeat=3, clip_hidden=True, motion=0.0):
    path = CameraPath.load(path or name)
    w, h = size
    aspect, px = w / h, w * h
    target = OffscreenTarget(ctx, size, samples=0)
    light, opt = Light(), RenderOptions(shadows=shadows, surfaces=surfaces, clip_hidden=clip_hidden, occlusion=clip_hidden)
    unshadowed = replace(opt, shadows=False)
    prof = PassProfiler(ctx)
    rows, passes, prev = [], [], {}
    for i in range(frames):
        t = i / max(frames - 1, 1)
        cam = path.camera(client.scene.world, t)
        settle(client, cam, size, far)
        focal = h / (2 * np.tan(np.radians(cam.fov) / 2))
        vp = cam.projection(aspect) @ cam.view()

        def lod(o=opt, c=cam, profiler=None):
            boxes = client.renderer.surface_boxes() if o.surfaces else None
            m = c.projection(aspect) @ c.view()

            def split():  # the occlusion test of the middle ring's tiles is the scene's Python
                return client.scene.frame(c.position, m, focal, client.renderer.occluded(c, aspect, o), boxes)
            target.use(clear=(0, 0, 0, 1))   # first: the test reads the bound target's size
            frame, py_ms = timed_py(split)
            return client.renderer.draw(frame, c, light, aspect, o, profiler=profiler), py_ms

        # --motion: the frame before each timed one is drawn ``motion`` metres back along the view, as
        # in flight; what the renderer keeps from its last frame (depth for clip
        # lines and occlusion) then comes from another camera, as it would
        back = (Camera(cam.position - motion * cam.forward, cam.target - motion * cam.forward, cam.up, cam.fov,
                       cam.near, cam.far) if motion > 0 else None)

        def step():
            if back is not None:
                lod(c=back)
            return timed(ctx, lod)

        if shadows:  # the same frame without shadows, side by side: the receivers' share of the frame
            lod(unshadowed)
            _, plain_wall, plain_cpu = timed(ctx, lambda: lod(unshadowed))
        lod()  # warm: first uploads of instance buffers, and depth for the next frame
        # the median of ``repeat`` timings: on a shared 2-core machine one timing of a frame
        # varied by 1.3x from run to run (7.0 to 8.8 fps on the same code)
        times = [step() for _ in range(repeat)]
        (st, py_ms), wall, cpu = times[int(np.argsort([t[1] for t in times])[len(times) // 2])]
        img = target.read()[..., :3].astype(np.float32) / 255
        prof.reset()
        if back is not None:
            lod(c=back)
        client.renderer.shadow_map.invalidate()  # the profiled frame pays for a fresh shadow map
        lod(profiler=prof)
        passes.append({k: vars(v).copy() for k, v in prof.passes.items()})
        # per screen pixel: the shadow map's fragments are its own texels', not the screen's
        screen = {k: v for k, v in prof.passes.items() if k not in ("shadow", "relight")}
        frags = sum(max(v.fragments, 0) for v in screen.values())
        passed = sum(max(v.passed, 0) for v in screen.values())
        quads = sum(v.triangles for k, v in screen.items() if k not in ("geometry", "terrain", "sky")) // 2
        row = {"world": name, "size": f"{w}x{h}", "frame": i, "wall_ms": wall, "cpu_ms": cpu, "python_ms": py_ms,
               "draw_calls": st.draw_calls, "quads": quads, "triangles": st.triangles,
               "rasterised_px": frags / px, "passed_px": passed / px,
               "shadow_redraw_ms": prof.passes["shadow"].wall_ms if "shadow" in prof.passes else 0.0}
        if shadows:
            row.update(plain_wall_ms=plain_wall, plain_cpu_ms=plain_cpu)
        if reference:
            # the plants within GEOMETRY_REACH come from the seed once a camera, outside the timing
            # (the LOD frame's arrive decoded)
            near_ring = ring_plants(client, client.scene.frame(cam.position, vp, focal, slices=False), cam.position,
                                    GEOMETRY_REACH, nearest=True, focal=focal)

            def geo(ring=False):
                target.use(clear=(0, 0, 0, 1))
                f = geometry_frame(client, with_ring(client.scene.frame(cam.position, vp, focal, slices=False),
                                                     near_ring))
                # drawn whole: clip lines and occlusion from the LOD frame's depth would be another picture's
                return client.renderer.draw(ring_reference(client, f, cam.position) if ring else f,
                                            cam, light, aspect, replace(opt, clip_hidden=False, occlusion=False))
            # timed as the speed-up's reference: plants to GEOMETRY_REACH as geometry, the rest as drawn
            _, gwall, gcpu = timed(ctx, geo)
            mid = target.read()[..., :3].astype(np.float32) / 255
            # compared against: the far ring's plants too (drawn untimed)
            geo(ring=True)
            ref = target.read()[..., :3].astype(np.float32) / 255
            row.update(geo_wall_ms=gwall, geo_cpu_ms=gcpu,
                       ssim=float(structural_similarity(img @ LUM, ref @ LUM, data_range=1.0)),
                       ssim_middle=float(structural_similarity(img @ LUM, mid @ LUM, data_range=1.0)),
                       color_error=float(np.abs(img - ref).mean() * 255))
            if pictures is not None and i in (0, frames // 2, frames - 1):
                Image.fromarray(np.hstack([(img * 255).astype(np.uint8), (ref * 255).astype(np.uint8)])).save(
                    pictures / f"frame_budget_{name}_{w}x{h}_{i}.png")
            if prev:
                row["pop_lod"] = float(np.abs(img - prev["lod"]).mean() * 255)
                row["pop_geo"] = float(np.abs(ref - prev["geo"]).mean() * 255)
            prev = {"lod": img, "geo": ref}
        rows.append(row)
        print(f"  {name} {w}x{h} frame {i + 1}/{frames}: {wall:.0f} ms wall, {cpu:.0f} ms CPU, "
              f"{row['rasterised_px']:.1f} frag/px" + (f", geometry {row['geo_wall_ms']:.0f} ms, SSIM "
                                                        f"{row['ssim']:.3f} (middle only {row['ssim_middle']:.3f})"
                                                        if reference else ""), flush=True)
    prof.release()
    target.release()
    return rows, passes


def timed_py(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, (time.perf_counter() - t0) * 1e3


def report(rows, passes, size_px):
    print("\n| world | size | frame | wall ms | CPU ms | Python ms | draws | quads | rasterised/px | passed/px "
          "| geometry ms | SSIM | colour err | pop LOD | pop geo |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        g = lambda k, f: (f.format(r[k]) if k in r else "-")  # noqa: E731
        print(f"| {r['world']} | {r['size']} | {r['frame']} | {r['wall_ms']:.0f} | {r['cpu_ms']:.0f} | "
              f"{r['python_ms']:.0f} | {r['draw_calls']} | {r['quads']:,} | {r['rasterised_px']:.1f} | "
              f"{r['passed_px']:.1f} | {g('geo_wall_ms', '{:.0f}')} | {g('ssim', '{:.3f}')} | "
              f"{g('color_error', '{:.1f}')} | {g('pop_lod', '{:.2f}')} | {g('pop_geo', '{:.2f}')} |")
    print("\nPer pass (medians over the path's frames):\n")
    print("| world | size | pass | wall ms | CPU ms | share of CPU | draws | quads/tris | rasterised/px | passed/px |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|")
    groups = {}
    for r, p in zip(rows, passes):
        groups.setdefault((r["world"], r["size"]), []).append(p)
    for (world, size), ps in groups.items():
        px = size_px[size]
        total = np.median([sum(v["cpu_ms"] for v in p.values()) for p in ps])
        for name in ps[0]:
            med = lambda k: float(np.median([p[name][k] for p in ps]))  # noqa: E731
            print(f"| {world} | {size} | {name} | {med('wall_ms'):.1f} | {med('cpu_ms'):.1f} | "
                  f"{100 * med('cpu_ms') / max(total, 1e-9):.0f}% | {med('draw_calls'):.0f} | {med('triangles'):,.0f} | "
                  f"{med('fragments') / px:.1f} | "
                  f"{'-' if med('passed') < 0 else format(med('passed') / px, '.1f')} |")
    print("\nSummary:\n")
    print("| world | size | median fps | worst / median frame | rasterised/px median / max | shadow redraw ms "
          "(share of a redrawn frame) | CPU with / without shadows (map cached) | geometry median ms "
          "| speed-up vs geometry | SSIM mean | SSIM mean, middle only | colour err mean | pop LOD / geo |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    summary = []
    for (world, size), _ in groups.items():
        rs = [r for r in rows if r["world"] == world and r["size"] == size]
        wall = np.array([r["wall_ms"] for r in rs])
        fr = np.array([r["rasterised_px"] for r in rs])
        s = {"world": world, "size": size, "fps_median": 1000 / np.median(wall),
             "worst_over_median": wall.max() / np.median(wall), "rasterised_median": float(np.median(fr)),
             "rasterised_max": float(fr.max()),
             "shadow_redraw_ms": float(np.median([r["shadow_redraw_ms"] for r in rs]))}
        s["shadow_share"] = s["shadow_redraw_ms"] / (np.median(wall) + s["shadow_redraw_ms"])
        if "plain_cpu_ms" in rs[0]:
            s["shadow_cpu_ratio"] = float(np.median([r["cpu_ms"] / r["plain_cpu_ms"] for r in rs]))
        if "geo_wall_ms" in rs[0]:
            gw = np.array([r["geo_wall_ms"] for r in rs])
            pops = [(r["pop_lod"], r["pop_geo"]) for r in rs if "pop_lod" in r]
            s.update(geo_median_ms=float(np.median(gw)), speedup=float(np.median(gw / wall)),
                     ssim=float(np.mean([r["ssim"] for r in rs])),
                     ssim_middle=float(np.mean([r["ssim_middle"] for r in rs])),
                     color_error=float(np.mean([r["color_error"] for r in rs])),
                     pop_ratio=float(np.mean([p[0] for p in pops]) / max(np.mean([p[1] for p in pops]), 1e-9))
                     if pops else float("nan"))
        summary.append(s)
        g = lambda k, f: (f.format(s[k]) if k in s else "-")  # noqa: E731
        print(f"| {world} | {size} | {s['fps_median']:.2f} | {s['worst_over_median']:.2f} | "
              f"{s['rasterised_median']:.1f} / {s['rasterised_max']:.1f} | "
              f"{s['shadow_redraw_ms']:.0f} ({100 * s['shadow_share']:.0f}%) | {g('shadow_cpu_ratio', '{:.2f}')} | "
              f"{g('geo_median_ms', '{:.0f}')} | "
              f"{g('speedup', '{:.1f}x')} | {g('ssim', '{:.3f}')} | {g('ssim_middle', '{:.3f}')} | "
              f"{g('color_error', '{:.1f}')} | "
              f"{g('pop_ratio', '{:.2f}')} |")
    return summary


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worlds", default="mixed-300,forest-1000,small-forest-300")
    ap.add_argument("--sizes", default="1024x768,640x480")
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--far", type=float, default=1500.0)
    ap.add_argument("--repeat", type=int, default=3, help="time each LOD frame this many times (median)")
    ap.add_argument("--no-reference", action="store_true", help="skip the full-geometry frames")
    ap.add_argument("--no-shadows", action="store_true", help="no sun shadow map (the frames of before)")
    ap.add_argument("--cache", default=None, help="server cache folder (default: the user cache)")
    ap.add_argument("--json", default=None, help="also write every number to this JSON file")
    ap.add_argument("--pictures", default=None, help="write LOD | geometry pictures of a few frames here")
    ap.add_argument("--cloud-switch", default=None,
                    help="override the LOD config's cloud_switch_px, e.g. 400,200,60 (the chain's switch heights)")
    ap.add_argument("--slice-fade", type=float, default=None,
                    help="override the LOD config's slice_fade on the client (the band where plants fade into slices)")
    ap.add_argument("--cloud-fade-s", type=float, default=None,
                    help="override the LOD config's cloud_fade_s on the client (0: chain levels crossfade by size)")
    ap.add_argument("--slice-fade-s", type=float, default=None,
                    help="override the LOD config's slice_fade_s on the client (0: plants and slices crossfade by distance)")
    ap.add_argument("--path", default=None, help="fly this camera path file instead of each world's own")
    ap.add_argument("--surfaces", action="store_true", help="canopy surfaces for tiles looked down on (opt-in)")
    ap.add_argument("--motion", type=float, default=0.0,
                    help="metres the camera moved since the frame before each timed one (flight; default 0)")
    ap.add_argument("--no-clip", action="store_true",
                    help="draw every tile, plant and slice whole (no occlusion or clip lines from the last frame's depth)")
    args = ap.parse_args()
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    pictures = Path(args.pictures) if args.pictures else None
    if pictures is not None:
        pictures.mkdir(parents=True, exist_ok=True)
    ctx = create_context(window=False)
    machine = f"{platform.processor() or platform.machine()}, {describe(ctx)}"
    print(f"command: {' '.join(sys.argv)}\nmachine: {machine}\n", flush=True)
    rows, passes = [], []
    with LocalServer(Path("/tmp/cloudforest-frame-budget-server.log"), cache=args.cache, workers=1) as server:
        for name in args.worlds.split(","):
            client = ForestClient(server.url, ctx, world=name, surfaces=args.surfaces)
            client.wait_ready(timeout=900)
            overrides = {k: v for k, v in (("slice_fade", args.slice_fade), ("cloud_fade_s", args.cloud_fade_s),
                                           ("slice_fade_s", args.slice_fade_s)) if v is not None}
            if args.cloud_switch:
                overrides["cloud_switch_px"] = tuple(float(v) for v in args.cloud_switch.split(","))
            if overrides:
                client.scene.lod = replace(client.scene.lod, **overrides)
            for size in sizes:
                r, p = fly(ctx, client, name, size, args.frames, not args.no_reference, args.far, pictures,
                           shadows=not args.no_shadows, path=args.path, surfaces=args.surfaces,
                           repeat=max(1, args.repeat), clip_hidden=not args.no_clip, motion=args.motion)
                rows += r
                passes += p
            client.close()
    summary = report(rows, passes, {f"{w}x{h}": w * h for w, h in sizes})
    if args.json:
        Path(args.json).write_text(json.dumps({"command": " ".join(sys.argv), "machine": machine, "rows": rows,
                                               "passes": passes, "summary": summary}, indent=1))


if __name__ == "__main__":
    main()
