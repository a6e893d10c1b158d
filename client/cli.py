"""``cloudforest-view``: the streaming viewer, in a window or headless.

With no ``--server`` it starts a local ``cloudforest-server`` as a child
process on a free loopback port and stops it on exit (the client never
imports the server; it runs it as a program). ``--server`` takes
``http(s)://host[:port]``; ``host:port`` without a scheme means
``http://host:port``. Every phase before the first frame (server start or
connection, world and species, first tiles) prints progress on stderr; an
unreachable server is an error after 15 s unless ``--wait`` is given.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import httpx

from .local_server import LocalServer, ServerStartError
from .startup import Heartbeat, check_world, normalise_url, wait_for_server


def parse_size(text: str) -> tuple[int, int]:
    """argparse type for WIDTHxHEIGHT (16..8192 per side)."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size {text!r} must look like 1024x768") from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise argparse.ArgumentTypeError(f"size {text!r} must be within 16..8192 per side")
    return w, h


def server_url(text: str) -> str:
    """argparse type for --server: the normalised base URL (see :func:`client.startup.normalise_url`)."""
    try:
        return normalise_url(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def main(argv=None) -> int:
    """The cloudforest-view command; returns the process exit code."""
    ap = argparse.ArgumentParser(prog="cloudforest-view", description=__doc__)
    ap.add_argument("--server", type=server_url, default=None,
                    help="server URL, e.g. http://127.0.0.1:8750; host:port means http://host:port "
                         "(default: start a local server)")
    ap.add_argument("--wait", type=float, nargs="?", const=math.inf, default=15.0, metavar="SECONDS",
                    help="keep trying to reach --server for SECONDS (default 15); --wait alone: until interrupted")
    ap.add_argument("--world", default=None, help="world name or id (default: the server's)")
    ap.add_argument("--headless", action="store_true", help="fly a camera path offscreen instead of a window")
    ap.add_argument("--path", default=None, help="camera path JSON, or a built-in world's name (default: the world's)")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--size", type=parse_size, default=(1024, 768))
    ap.add_argument("--out", default="out/flythrough")
    ap.add_argument("--save-every", type=int, default=1, help="write every n-th frame as PNG (0: none)")
    ap.add_argument("--lighting", choices=("normal", "prelit", "color"), default="normal")
    ap.add_argument("--debug-lod", action="store_true", help="colour plants and tiles by LOD class")
    ap.add_argument("--surfaces", action="store_true",
                    help="canopy surfaces for tiles looked down on: about 2x the frame rate over a forest seen "
                         "from above, a foil-like canopy at grazing angles (docs/results.md, frame budget)")
    ap.add_argument("--no-shadows", action="store_true",
                    help="no sun shadow map (plants on plants and on the ground); the picture of before")
    ap.add_argument("--no-clip", action="store_true",
                    help="draw every tile, plant and slice whole: none left out or cut off below what the last "
                         "frame's depth hides (the same picture, more fragments: for comparing)")
    ap.add_argument("--samples", type=int, default=None,
                    help="MSAA samples (default 4 on a GPU, 0 on llvmpipe, where 4x costs about 8x)")
    ap.add_argument("--far", type=float, default=None, help="view distance in metres (default: the path's)")
    ap.add_argument("--cache", default=None, help="the local server's cache folder")
    ap.add_argument("--client-cache", default=None, help="the client's asset cache folder")
    args = ap.parse_args(argv)
    if args.frames < 1:
        ap.error("--frames must be >= 1")
    if not args.wait > 0:
        ap.error(f"--wait {args.wait:g} must be a positive number of seconds")
    out = Path(args.out)
    try:
        with Heartbeat() as beat:
            if args.server:
                wait_for_server(args.server, args.wait)
                if args.world:
                    check_world(args.server, args.world)
                return run(args, args.server, out, beat)
            log = out / "server.log"
            beat.phase(f"starting a local cloudforest-server (world {args.world or 'the default'}, log {log})",
                       lambda: "waiting for it to answer /api/health")
            with LocalServer(log, world=args.world, cache=args.cache, workers=1) as server:
                beat.done(f"local server ready at {server.url}")
                return run(args, server.url, out, beat)
    except ServerStartError as err:  # its first line holds the server's reason when it gave one
        print(f"cloudforest-view: error: {str(err).splitlines()[0] if err.reason else err}", file=sys.stderr)
        return 2
    except (RuntimeError, ValueError, TimeoutError, ConnectionError, httpx.HTTPError) as err:
        print(f"cloudforest-view: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def render_options(args):
    """The renderer's options the command line asks for."""
    from .renderer import RenderOptions
    return RenderOptions(lighting=args.lighting, debug_lod=args.debug_lod, shadows=not args.no_shadows,
                         surfaces=args.surfaces, clip_hidden=not args.no_clip,
                         occlusion=not args.no_clip)


def run(args, url: str, out: Path, beat: Heartbeat) -> int:
    """Draw from the server at ``url``: a window when there is a display, else the headless fly-through."""
    options = render_options(args)
    if args.headless or not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return run_headless(args, url, out, options, beat)
    from .viewer import run_window
    return run_window(url, args.world, args.size, options, args.client_cache)


def server_bakes(url: str) -> str:
    """How many assets the server has baked so far, for a progress line."""
    return f"the server has baked {httpx.get(url + '/api/health', timeout=1).json()['bakes']} assets"


def run_headless(args, url: str, out: Path, options, beat: Heartbeat) -> int:
    """The headless fly-through on an EGL context: PNG frames, stats.csv and summary.json under ``out``."""
    from shared.gl.context import create_context, is_software

    from .app import ForestClient
    from .camera_path import CameraPath
    from .headless import fly
    world = args.world or "the server's default world"
    client = None
    beat.phase(f"loading {world}: its welcome, then every species' model and clouds",
               lambda: "waiting for the server's welcome" if client is None or client.welcome is None else
               f"{client.assets.requests} assets downloaded ({client.assets.downloaded / 1e6:.1f} MB), "
               f"{server_bakes(url)} (a first run bakes every species' clouds)")
    ctx = create_context(window=False)
    client = ForestClient(url, ctx, world=args.world, cache_dir=args.client_cache, surfaces=args.surfaces)
    try:
        client.wait_ready()
        name = client.scene.world.name
        beat.done(f"world {name}: {len(client.welcome['species'])} species ready")
        shipped = name in ("mixed-300", "forest-1000", "small-forest-300", "endless")
        path = CameraPath.load(args.path or (name if shipped else "mixed-300"))
        if args.far:
            path.far = args.far
        beat.phase("first tiles: terrain, plants, far and horizon tiles for the first camera",
                   lambda: f"{client.stream.frames_received} tiles received "
                           f"({client.stream.bytes_received / 1e6:.1f} MB), {server_bakes(url)}")
        ready = first_tiles(client, path, args.size)
        beat.done("first tiles on hand" if ready else "first tiles still incomplete; flying on")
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


def first_tiles(client, path, size: tuple[int, int], wait: float = 120.0) -> bool:
    """Send the path's first camera and wait (up to ``wait`` s) until its tiles are on hand and uploaded,
    so this phase reports its own progress; the fly-through's first frame then starts at once."""
    cam = path.camera(client.scene.world, 0.0)
    deadline = time.time() + wait
    client.update(cam, size, path.far)
    while not client.complete():
        if time.time() > deadline:
            return False
        time.sleep(0.02)
        client.update(cam, size, path.far)
    return True


if __name__ == "__main__":
    sys.exit(main())
