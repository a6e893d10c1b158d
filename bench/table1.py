"""The paper's Table 1, reproduced side by side, plus quality in motion.

    .venv/bin/python bench/table1.py [--frames 6] [--size 1024x768] [--samples 4] [--worlds ...]

For each built-in world along its camera path, in one run on one machine:

- ``lod``: the system as shipped (geometry near, crossfade band, billboard
  clouds, merged far tiles, horizon tiles);
- ``no-merge``: the same, but the far ring drawn as per-plant coarse clouds
  (plants generated locally for the far tiles' base tiles) instead of merged tiles;
- ``geometry``: full geometry for every plant of the level-0 tiles within
  GEOMETRY_REACH (150 m, the middle ring's end before slices moved to 90 m:
  the same reference whatever the LOD config; beyond it as in ``lod``), the
  naive baseline and the quality reference.

Columns as the paper's: plant positions, displayed plants, handled vertices
(triangles x 3 submitted), frame rate min / median / max, plus draw calls and
bytes streamed. SSIM and mean colour error of ``lod`` against ``geometry``
per frame go to docs/img/results/quality_in_motion.png.
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
from PIL import Image
from skimage.metrics import structural_similarity

from client.app import ForestClient
from client.camera_path import CameraPath
from client.local_server import LocalServer
from client.renderer import RenderOptions
from shared.gl.context import create_context, describe
from shared.render.lighting import Light
from shared.gl.target import OffscreenTarget
from shared.cloud.params import COARSE_LEVEL
from shared.world.far_tile import far_species_mask
from shared.world.placement import count_plants, plants_in_tile

PAPER = {"mixed-300": ("Fig. 5/6", "365,000", "20,000-25,000", "500,000-15,000,000", "4-7"),
         "forest-1000": ("Fig. 7/8", "390,000", "5,000-10,000", "15,000,000-150,000,000", "2-5"),
         "small-forest-300": ("Fig. 9/10", "-", "-", "-", "-")}
OUT = Path(__file__).resolve().parents[1] / "docs" / "img" / "results"


def settle(client, cam, size, far, timeout=600):
    deadline = time.time() + timeout
    client.update(cam, size, far)
    while not client.complete() and time.time() < deadline:
        time.sleep(0.05)
        client.update(cam, size, far)


def no_merge_frame(client, frame):
    world = client.scene.world
    coarse = [[] for _ in world.species]
    for key, lod, _ in client.scene.wanted:
        if key[3] != "far":
            continue
        level, x, z = key[:3]
        keep = far_species_mask(client.scene.heights, level)  # the species the far tile holds
        n = 1 << level
        for bx in range(x * n, (x + 1) * n):
            for bz in range(z * n, (z + 1) * n):
                p = plants_in_tile(world, bx, bz)
                for s in range(len(world.species)):
                    sel = (p.species == s) & keep[s]
                    if sel.any():
                        coarse[s].append(np.column_stack([p.positions[sel], p.scale[sel], np.cos(p.rotation[sel]),
                                                          np.sin(p.rotation[sel]), np.full(sel.sum(), 0.5)]))
    for s in range(len(world.species)):
        extra = np.concatenate(coarse[s]).astype(np.float32) if coarse[s] else None
        if extra is not None:
            lv = COARSE_LEVEL if len(frame.billboards[s]) > COARSE_LEVEL else -1  # far tiles merge this level
            have = frame.billboards[s][lv]
            frame.billboards[s][lv] = extra if have is None else np.concatenate([have, extra])
    frame.far = []
    return frame


# The reference draws the far ring's level-0 tiles (far tiles and slices) up to this distance as
# their plants, each as this chain level's cloud (16 billboards: finer than any far representation),
# so that its SSIM sees what happens beyond the middle ring; farther tiles stay as the LOD draws them.
RING_REACH = 400.0
RING_LEVEL = 1
# The geometry reference draws every plant of the level-0 tiles whose nearest point lies within this
# distance as geometry: the middle ring's end before slices moved to 90 m, so that the speed-up and
# the SSIM measure one reference whatever the LOD config draws as plants.
GEOMETRY_REACH = 150.0


def ring_plants(client, frame, eye, reach=RING_REACH, nearest=False, focal=None):
    """(keys, rows): ``frame``'s level-0 far and horizon tiles within ``reach`` of ``eye`` (their
    centre's distance, or with ``nearest`` their nearest point's) and, per species, their plants as
    instance rows (implicit forest: the plants come from the seed): the species a far tile holds,
    or with ``focal`` (pixels per metre at 1 m) every plant the middle ring would draw, all species
    at least ``min_pixels`` tall on screen, as the scene picks them."""
    world, scene = client.scene.world, client.scene
    keep_species = np.ones(len(world.species), bool) if focal else far_species_mask(scene.heights, 0)
    e3 = np.asarray(eye, np.float64)
    replaced, rows = set(), [[] for _ in world.species]
    for kind in ("far", "horizon"):
        for ref, _ in getattr(frame, kind):
            if ref.level != 0 or ref.key in replaced:
                continue
            lo = np.array([ref.x, ref.z]) * world.tile_size
            e = e3[[0, 2]]
            point = np.clip(e, lo, lo + world.tile_size) if nearest else lo + 0.5 * world.tile_size
            if np.hypot(*(point - e)) > reach:
                continue
            replaced.add(ref.key)
            p = plants_in_tile(world, ref.x, ref.z)
            shown = np.ones(len(p.species), bool)
            if focal:
                dist = np.maximum(np.linalg.norm(p.positions - e3, axis=1), 1e-3)
                shown = scene.heights[p.species] * p.scale * focal / dist >= scene.lod.min_pixels
            for s in np.flatnonzero(keep_species):
                m = (p.species == s) & shown
                if np.any(m):
                    rows[s].append(np.column_stack([p.positions[m], p.scale[m], np.cos(p.rotation[m]),
                                                    np.sin(p.rotation[m]), np.full(int(m.sum()), 0.5)]))
    return replaced, rows


def with_ring(frame, ring):
    """``frame`` with the tiles of ``ring`` (:func:`ring_plants`) drawn as their plants, each as an
    instanced cloud of chain level RING_LEVEL, instead of as far tiles or slices."""
    replaced, rows = ring
    frame.far = [(r, t) for r, t in frame.far if r.key not in replaced]
    frame.horizon = [(r, t) for r, t in frame.horizon if r.key not in replaced]
    for s, parts in enumerate(rows):
        if parts:
            extra = np.concatenate(parts).astype(np.float32)
            old = frame.billboards[s][RING_LEVEL]
            frame.billboards[s][RING_LEVEL] = extra if old is None else np.concatenate([old, extra])
    return frame


def ring_reference(client, frame, eye, reach=RING_REACH, nearest=False, focal=None):
    """``frame`` with its far and horizon tiles near ``eye`` as their plants (:func:`ring_plants`)."""
    return with_ring(frame, ring_plants(client, frame, eye, reach, nearest, focal))


def geometry_frame(client, frame):
    """Every near/middle plant as full geometry."""
    for s in range(len(frame.geometry)):
        parts = [a for a in (frame.geometry[s], *frame.billboards[s]) if a is not None]
        if parts:
            g = np.concatenate(parts).copy()
            g[:, 6] = 1.0
            frame.geometry[s] = g
        frame.billboards[s] = [None] * len(frame.billboards[s])
    return frame


def run_world(ctx, url, name, frames, size, samples, far):
    client = ForestClient(url, ctx, world=name)
    client.wait_ready(timeout=900)
    path = CameraPath.load(name)
    w, h = size
    aspect = w / h
    target = OffscreenTarget(ctx, size, samples=samples)
    light = Light()
    opt = RenderOptions()
    rows = {m: [] for m in ("lod", "no-merge", "geometry")}
    quality = []
    for i in range(frames):
        t = i / max(frames - 1, 1)
        cam = path.camera(client.scene.world, t)
        settle(client, cam, size, far)
        focal = h / (2 * np.tan(np.radians(cam.fov) / 2))
        imgs = {}
        for mode in rows:
            # the reference's plants are whole where the slice band would fade them into slices
            frame = client.scene.frame(cam.position, cam.projection(aspect) @ cam.view(), focal,
                                       slices=mode != "geometry")
            counts = dict(frame.plants)
            if mode == "no-merge":
                frame = no_merge_frame(client, frame)
            elif mode == "geometry":  # every plant within GEOMETRY_REACH, whatever the LOD config
                frame = geometry_frame(client, ring_reference(client, frame, cam.position, GEOMETRY_REACH,
                                                              nearest=True, focal=focal))
            if mode != "geometry":  # warm: a mode's first draw pays for its instance buffers; the
                # geometry frames take seconds
                target.use(clear=(0, 0, 0, 1))
                client.renderer.draw(frame, cam, light, aspect, opt)
            target.use(clear=(0, 0, 0, 1))
            ctx.finish()  # llvmpipe draws asynchronously: the warm draw's work must not land in the timing
            t0 = time.perf_counter()
            st = client.renderer.draw(frame, cam, light, aspect, opt)
            ctx.finish()
            ms = (time.perf_counter() - t0) * 1e3
            imgs[mode] = target.read()[..., :3]
            rows[mode].append({"ms": ms, "calls": st.draw_calls, "tris": st.triangles, **counts})
        a, b = imgs["lod"].astype(float) / 255, imgs["geometry"].astype(float) / 255
        lum = np.array([0.2126, 0.7152, 0.0722])
        quality.append({"t": t, "ssim": float(structural_similarity(a @ lum, b @ lum, data_range=1.0)),
                        "color_error": float(np.abs(a - b).mean() * 255)})
        if i in (0, frames // 2, frames - 1):
            Image.fromarray(np.hstack([imgs["lod"], imgs["geometry"]])).save(OUT / f"{name}_frame{i}.png")
        print(f"  {name} frame {i + 1}/{frames}: " + ", ".join(f"{m} {r[-1]['ms']:.0f} ms" for m, r in rows.items()),
              flush=True)
    plants = sum(count_plants(client.scene.world).values())
    streamed = client.stream.bytes_received
    target.release()
    client.close()
    return plants, rows, quality, streamed


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=6)
    ap.add_argument("--size", default="1024x768")
    ap.add_argument("--samples", type=int, default=4)
    ap.add_argument("--far", type=float, default=1500.0)
    ap.add_argument("--worlds", default="mixed-300,forest-1000,small-forest-300")
    ap.add_argument("--cache", default=None, help="server cache (default: the user cache)")
    args = ap.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    OUT.mkdir(parents=True, exist_ok=True)
    ctx = create_context(window=False)
    machine = f"{platform.processor() or platform.machine()}, {describe(ctx)}"
    print(f"command: {' '.join(sys.argv)}\nmachine: {machine}\n", flush=True)
    results = {}
    with LocalServer(Path("/tmp/cloudforest-table1-server.log"), cache=args.cache, workers=1) as server:
        for name in args.worlds.split(","):
            results[name] = run_world(ctx, server.url, name, args.frames, size, args.samples, args.far)
    print(f"\n| scene | mode | plant positions | displayed plants (near / band / middle) | handled vertices "
          f"| fps min / median / max | draw calls | MB streamed | machine |")
    print("|---|---|---:|---|---:|---|---:|---:|---|")
    summary = {}
    for name, (plants, rows, quality, streamed) in results.items():
        for mode, rs in rows.items():
            fps = 1000.0 / np.array([r["ms"] for r in rs])
            disp = " / ".join(f"{np.mean([r[k] for r in rs]):,.0f}" for k in ("near", "band", "middle"))
            print(f"| {name} | {mode} | {plants:,} | {disp} | {3 * np.mean([r['tris'] for r in rs]):,.0f} | "
                  f"{fps.min():.2f} / {np.median(fps):.2f} / {fps.max():.2f} | {np.mean([r['calls'] for r in rs]):.0f} | "
                  f"{streamed / 1e6:.1f} | {machine.split(',')[0]}, {describe(ctx).split(' (')[0]}, {args.samples}x MSAA |")
        p = PAPER.get(name)
        if p:
            print(f"| {name} | paper ({p[0]}, 2005 GPU) | {p[1]} | {p[2]} | {p[3]} | {p[4]} | - | - | 2005 hardware |")
        summary[name] = {"plants": plants, "quality": quality,
                         "rows": {m: rs for m, rs in rows.items()}, "streamed": streamed}
    (OUT / "table1.json").write_text(json.dumps({"machine": machine, "args": vars(args), "worlds": summary}, indent=1))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for name, (_, _, quality, _) in results.items():
        ts = [q["t"] for q in quality]
        axes[0].plot(ts, [q["ssim"] for q in quality], "o-", label=name)
        axes[1].plot(ts, [q["color_error"] for q in quality], "o-", label=name)
    axes[0].set_ylabel("SSIM, LOD vs full geometry")
    axes[1].set_ylabel("mean colour error (0-255)")
    for ax in axes:
        ax.set_xlabel("position along the camera path")
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(OUT / "quality_in_motion.png", dpi=90)


if __name__ == "__main__":
    main()
