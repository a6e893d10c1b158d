"""``cloudforest-server``: serve a world, or pre-bake its assets."""
from __future__ import annotations

import argparse
import json
import logging
import sys

from .cli_args import glue_negative_values, parse_region


def _common(p):
    p.add_argument("--world", default=None, help="built-in world name or id, or a .json/.toml file (default mixed-300)")
    p.add_argument("--cache", default=None, help="cache folder (default ~/.cache/cloudforest)")
    p.add_argument("--cache-size", type=float, default=2.0, help="cache bound in GiB (default 2)")
    p.add_argument("--workers", type=int, default=1, help="bake worker processes (default 1)")
    p.add_argument("--wire", choices=("compact", "exact"), default="compact",
                   help="compact (default): WebP atlases and far tiles as plant lists; "
                        "exact: lossless atlases and merged far tiles (5 to 100x more bytes)")


def main(argv=None) -> int:
    """Entry point of ``cloudforest-server`` (``serve`` or ``prebake``); returns the exit status."""
    ap = argparse.ArgumentParser(prog="cloudforest-server", description=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)
    s = sub.add_parser("serve", help="run the HTTP + websocket server")
    _common(s)
    s.add_argument("--host", default="127.0.0.1")
    s.add_argument("--port", type=int, default=8750)
    s.add_argument("--log-level", default="info")
    s.add_argument("--allow-origin", action="append", default=[], metavar="ORIGIN",
                   help="an Origin /ws accepts besides none and the server's own host (repeatable; * for any)")
    s.add_argument("--max-connections", type=int, default=256, help="websocket sessions at once (default 256)")
    s.add_argument("--idle-timeout", type=float, default=600.0,
                   help="seconds without a client frame before a session is closed (default 600)")
    s.add_argument("--max-pending-bakes", type=int, default=64, help="bakes queued or running at once (default 64)")
    s.add_argument("--log-rate", type=float, default=50.0, help="log records per second before lines are dropped")
    b = sub.add_parser("prebake", help="bake a region's assets into the cache")
    _common(b)
    b.add_argument("--region", default=None, help="x0,z0,x1,z1 in metres (default: the world's extent)")
    b.add_argument("--levels", default="0,1", help="pyramid levels of far/horizon tiles (default 0,1)")
    b.add_argument("--dask", default=None, help="a Dask scheduler address to bake on instead of local workers")
    b.add_argument("--summary", default="prebake-summary.json")
    args = ap.parse_args(glue_negative_values(list(sys.argv[1:] if argv is None else argv)))
    from shared.world.heap import keep_freed_memory
    keep_freed_memory()  # instance tiles place plants: numpy temporaries of some MiB, again and again

    from .cache import AssetCache
    from .forest import resolve_world
    try:
        if args.workers < 1:
            raise ValueError(f"--workers {args.workers} must be at least 1")
        world = resolve_world(args.world)
        cache = AssetCache(args.cache, max_bytes=int(args.cache_size * 2**30))
    except (ValueError, OSError) as err:
        print(f"cloudforest-server: error: {err}", file=sys.stderr)
        return 2
    if args.command == "serve":
        import uvicorn

        from .app import create_app
        from .bakery import Bakery
        from .limits import Limits
        from .lograte import limit_log_rate
        try:
            limits = Limits(max_connections=args.max_connections, idle_timeout=args.idle_timeout,
                            max_pending_bakes=args.max_pending_bakes, log_rate=args.log_rate,
                            origins=tuple(args.allow_origin))
        except ValueError as err:
            print(f"cloudforest-server: error: {err}", file=sys.stderr)
            return 2
        logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
        app = create_app(world, cache, Bakery(args.workers), limits, wire=args.wire)
        # Tiles are already compact binary; per-message deflate cut throughput 12-15x (bench_server).
        # limit_concurrency bounds open connections (503 past it), so file descriptors never run out.
        config = uvicorn.Config(app, host=args.host, port=args.port, log_level=args.log_level, ws_max_size=1 << 20,
                                ws_per_message_deflate=False, limit_concurrency=limits.max_connections + 256)
        limit_log_rate(limits.log_rate, limits.log_burst)
        print(f"serving world {world.name} ({world.id}) on http://{args.host}:{args.port} "
              f"(API docs at /docs, cache {cache.root})", flush=True)
        uvicorn.Server(config).run()
        return 0
    from .prebake import prebake
    try:
        region = parse_region(args.region)
        levels = tuple(int(v) for v in args.levels.split(","))
        summary = prebake(world, cache, region, levels, args.workers, args.dask, args.summary, wire=args.wire)
    except ValueError as err:
        print(f"cloudforest-server: error: {err}", file=sys.stderr)
        return 2
    print(json.dumps(summary, indent=2))
    return 0 if summary["failed"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
