"""Bytes on the wire: compact encoding (WebP atlases, 16-bit models, far tiles as plant lists) against exact.

    .venv/bin/python bench/bench_wire.py [--worlds forest-1000,mixed-300] [--frames 8] [--quick]

For each world, two local servers on one cache, ``--wire exact`` (lossless atlases,
merged far-tile vertices: what the project sent before) and ``--wire compact`` (the
default), and a fresh client of each fly the world's built-in path headless. The
table gives the bytes streamed per tile kind, the species assets downloaded over
REST, the ratio, the client's decode time per tile kind, and the SSIM of every
compact frame against the exact frame of the same camera (scikit-image, RGB). A
second table splits the species assets by part: each zip entry's stored bytes,
summed over the species (an exact atlas holds its alpha; a compact one's masks
are counted apart).
A first run bakes both variants of every asset on the path (minutes); later runs
read them from the cache.
"""
from __future__ import annotations

import argparse
import io
import json
import shutil
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np
from PIL import Image
from skimage.metrics import structural_similarity

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from client.app import ForestClient  # noqa: E402
from client.camera_path import CameraPath  # noqa: E402
from client.headless import fly  # noqa: E402
from client.local_server import LocalServer  # noqa: E402
from shared.gl.context import create_context, describe  # noqa: E402
from shared.plant.mesh_codec import MESH_ARRAYS  # noqa: E402

OUT = ROOT / "docs" / "img"
KINDS = ("instances", "far", "horizon")
ATLASES = ("color", "back", "prelit", "normal", "visibility")


def _part(asset: str, entry: str) -> str:
    """Which part of a species asset a zip entry (``name[.field].npy``) belongs to."""
    name = entry.removesuffix(".npy")
    base = name.split(".")[0]
    if asset == "model":
        return "mesh" if base in MESH_ARRAYS else "textures" if base.startswith("texture_") else "hierarchy, header"
    if name.endswith(".alpha"):
        return "coverage masks"
    return base if base in ATLASES else "quads, header"


def asset_parts(client) -> dict[str, int]:
    """Stored bytes of the species assets ``client`` downloaded, by "model: part" and "cloud L: part"."""
    out = {}
    for s in client.welcome["species"]:
        for what, aid in [("model", s["model"])] + [(f"cloud {i}", a) for i, a in enumerate(s["chain"])]:
            with zipfile.ZipFile(io.BytesIO(client.assets.store.get(aid))) as z:
                for info in z.infolist():
                    key = f"{what}: {_part(what.split()[0], info.filename)}"
                    out[key] = out.get(key, 0) + info.compress_size
    return out


def flight(ctx, world: str, wire: str, cache: Path, frames: int, size, out: Path) -> dict:
    """One headless flight of ``world``'s path from a fresh client against a ``--wire`` server."""
    t0 = time.perf_counter()
    with LocalServer(out / "server.log", world=world, cache=cache, args=("--wire", wire)) as srv:
        client = ForestClient(srv.url, ctx, world=world, cache_dir=tempfile.mkdtemp(prefix="cf-client-"))
        try:
            client.wait_ready(timeout=900)
            path = CameraPath.load(world)
            summary = fly(client, path, frames, size, out, samples=0, progress=True, wait=600)
            decode = dict(client.decoder.seconds_by_kind)
            counts = dict(client.decoder.tiles_by_kind)
            parts = asset_parts(client)
        finally:
            client.close()
            shutil.rmtree(client.assets.store.root, ignore_errors=True)
    return {"tile_bytes": summary["tile_bytes"], "assets": summary["asset_bytes_downloaded"], "asset_parts": parts,
            "stream": summary["bytes_received"], "decode_s": decode, "tiles": counts,
            "seconds": time.perf_counter() - t0, "errors": summary["errors"]}


def ssim_frames(a: Path, b: Path, frames: int) -> list[float]:
    out = []
    for i in range(frames):
        x = np.asarray(Image.open(a / f"frame_{i:04d}.png"))
        y = np.asarray(Image.open(b / f"frame_{i:04d}.png"))
        out.append(float(structural_similarity(x, y, channel_axis=2, data_range=255)))
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", default="forest-1000,mixed-300")
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--size", default="1024x768")
    ap.add_argument("--cache", default=None, help="server cache shared by both variants (default: the user cache)")
    ap.add_argument("--quick", action="store_true", help="4 frames at 640x480")
    ap.add_argument("--json", default=None, help="also write the results here")
    args = ap.parse_args()
    if args.quick:
        args.frames, args.size = 4, "640x480"
    size = tuple(int(v) for v in args.size.split("x"))
    cache = Path(args.cache) if args.cache else Path.home() / ".cache" / "cloudforest"
    ctx = create_context(window=False)
    work = Path(tempfile.mkdtemp(prefix="cf-wire-"))
    print(f"renderer: {describe(ctx)}; {args.frames} frames at {args.size}; server cache {cache}", flush=True)
    results = {}
    for world in args.worlds.split(","):
        runs = {}
        for wire in ("exact", "compact"):
            print(f"{world}, --wire {wire}:", flush=True)
            runs[wire] = flight(ctx, world, wire, cache, args.frames, size, work / world / wire)
        runs["ssim"] = ssim_frames(work / world / "exact", work / world / "compact", args.frames)
        mid = args.frames // 2
        pair = [np.asarray(Image.open(work / world / w / f"frame_{mid:04d}.png")) for w in ("exact", "compact")]
        Image.fromarray(np.hstack(pair)).save(OUT / f"wire_{world}.png")
        results[world] = runs

    print(f"\n{args.frames} frames of each world's path at {args.size}; bytes received by a fresh client\n")
    print("| world | what | exact MB | compact MB | ratio | decode ms/tile exact | compact |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for world, r in results.items():
        ex, co = r["exact"], r["compact"]
        for kind in KINDS:
            a, b = ex["tile_bytes"].get(kind, 0), co["tile_bytes"].get(kind, 0)
            ms = [1e3 * x["decode_s"].get(kind, 0) / max(x["tiles"].get(kind, 0), 1) for x in (ex, co)]
            print(f"| {world} | {kind} tiles ({co['tiles'].get(kind, 0)}) | {a / 1e6:.2f} | {b / 1e6:.2f} | "
                  f"{a / max(b, 1):.1f}x | {ms[0]:.1f} | {ms[1]:.1f} |")
        a, b = sum(ex["tile_bytes"].values()), sum(co["tile_bytes"].values())
        print(f"| {world} | **all tiles** | {a / 1e6:.2f} | {b / 1e6:.2f} | **{a / max(b, 1):.1f}x** | | |")
        print(f"| {world} | species assets (REST) | {ex['assets'] / 1e6:.2f} | {co['assets'] / 1e6:.2f} | "
              f"{ex['assets'] / max(co['assets'], 1):.1f}x | | |")
        a, b = a + ex["assets"], b + co["assets"]
        print(f"| {world} | **tiles + assets** | {a / 1e6:.2f} | {b / 1e6:.2f} | **{a / max(b, 1):.1f}x** | | |")
    world, first = next(iter(results.items()))
    ex, co = first["exact"]["asset_parts"], first["compact"]["asset_parts"]
    print(f"\n{world}'s species assets by part (stored bytes of their zip entries)\n")
    print("| part | exact MB | compact MB | ratio |")
    print("|---|---:|---:|---:|")
    for key in sorted(set(ex) | set(co), key=lambda k: (k.split(":")[0], -ex.get(k, 0), -co.get(k, 0))):
        a, b = ex.get(key, 0), co.get(key, 0)
        print(f"| {key} | {a / 1e6:.3f} | {b / 1e6:.3f} | {f'{a / b:.1f}x' if a and b else ''} |")
    print("\n| world | frame SSIM compact vs exact: min | mean | errors |")
    print("|---|---:|---:|---|")
    for world, r in results.items():
        s = r["ssim"]
        print(f"| {world} | {min(s):.4f} | {np.mean(s):.4f} | {len(r['exact']['errors']) + len(r['compact']['errors'])} |")
    print(f"\npictures: {OUT}/wire_<world>.png (exact | compact, middle frame); frames under {work}")
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
