"""``cloudforest-view``: the streaming viewer, in a window or headless.

With no ``--server`` it starts a local ``cloudforest-server`` as a child
process on a free loopback port and stops it on exit (the client never
imports the server; it runs it as a program).
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .local_server import LocalServer


def parse_size(text: str) -> tuple[int, int]:
    """argparse type for WIDTHxHEIGHT (16..8192 per side)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size {text!r} must look like 1024x768") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise argparse.ArgumentTypeError(f"size {text!r} must be within 16..8192 per side")
    return w, h


def main(argv=None) -> int:
    """The cloudforest-view command; returns the process exit code."""
    ap = argparse.ArgumentParser(prog="cloudforest-view", description=__doc__)
    ap.add_argument("--server", default=None, help="server URL, e.g. http://127.0.0.1:8750 (default: start one)")
    ap.add_argument("--world", default=None, help="world name or id (default: the server's)")
    ap.add_argument("--headless", action="store_true", help="fly a camera path offscreen instead of a window")
    ap.add_argument("--path", default=None, help="camera path JSON, or a built-in world's name (default: the world's)")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--size", type=parse_size, default=(1024, 768))
    ap.add_argument("--out", default="out/flythrough")
    ap.add_argument("--save-every", type=int, default=1, help="write every n-th frame as PNG (0: none)")
    ap.add_argument("--lighting", choices=("normal", "prelit", "color"), default="normal")
    ap.add_argument("--debug-lod", action="store_true", help="colour plants and tiles by LOD class")
    ap.add_argument("--samples", type=int, default=None,
                    help="MSAA samples (default 4 on a GPU, 0 on llvmpipe, where 4x costs about 8x)")
    ap.add_argument("--far", type=float, default=None, help="view distance in metres (default: the path's)")
    ap.add_argument("--cache", default=None, help="the local server's cache folder")
    ap.add_argument("--client-cache", default=None, help="the client's asset cache folder")
    args = ap.parse_args(argv)
    if args.frames < 1:
        ap.error("--frames must be >= 1")
    out = Path(args.out)
    try:
        if args.server:
            return run(args, args.server.rstrip("/"), out)
        with LocalServer(out / "server.log", world=args.world, cache=args.cache, workers=1) as server:
            return run(args, server.url, out)
    except (RuntimeError, ValueError, TimeoutError) as err:
        print(f"cloudforest-view: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def run(args, url: str, out: Path) -> int:
    """Draw from the server at ``url``: a window when there is a display, else the headless fly-through."""
    from .renderer import RenderOptions
    options = RenderOptions(lighting=args.lighting, debug_lod=args.debug_lod)
    if args.headless or not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return run_headless(args, url, out, options)
    from .viewer import run_window
    return run_window(url, args.world, args.size, options, args.client_cache)


def run_headless(args, url: str, out: Path, options) -> int:
    """The headless fly-through on an EGL context: PNG frames, stats.csv and summary.json under ``out``."""
    from shared.gl.context import create_context

    from .app import ForestClient
    from .camera_path import CameraPath
    from .headless import fly
    ctx = create_context(window=False)
    client = ForestClient(url, ctx, world=args.world, cache_dir=args.client_cache)
    try:
        client.wait_ready()
        name = client.scene.world.name
        shipped = name in ("mixed-300", "forest-1000", "small-forest-300", "endless")
        path = CameraPath.load(args.path or (name if shipped else "mixed-300"))
        if args.far:
            path.far = args.far
        from shared.gl.context import is_software
        samples = args.samples if args.samples is not None else (0 if is_software(ctx) else 4)
        summary = fly(client, path, args.frames, args.size, out, options, save_every=args.save_every,
                      samples=samples)
    finally:
        client.close()
    fm = summary["frame_ms"]
    print(f"{summary['frames']} frames of {summary['world']} at {args.size[0]}x{args.size[1]} "
          f"({summary['samples']}x MSAA) on {summary['renderer']}: "
          f"frame time min/median/max {fm['min']:.0f}/{fm['median']:.0f}/{fm['max']:.0f} ms, "
          f"{summary['draw_calls_mean']:.0f} draw calls, {summary['bytes_received'] / 1e6:.1f} MB streamed")
    print(f"pictures, stats.csv and summary.json in {out.resolve()}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
