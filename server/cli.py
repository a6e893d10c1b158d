"""``cloudforest-server``: serve a world, or pre-bake its assets."""
from __future__ import annotations

import argparse
import json
import logging
import os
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
    s.add_argument("--processes", type=int, default=1,
                   help="server processes accepting on the one port, each with its own event loop (default 1)")
    # Set by the parent of --processes N for each child it starts (not for people).
    s.add_argument("--fd", type=int, default=None, help=argparse.SUPPRESS)
    s.add_argument("--process", default="0/1", help=argparse.SUPPRESS)
    s.add_argument("--parent-pid", type=int, default=None, help=argparse.SUPPRESS)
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
        if args.command == "serve" and args.processes < 1:
            raise ValueError(f"--processes {args.processes} must be at least 1")
        world = resolve_world(args.world)
        cache = AssetCache(args.cache, max_bytes=int(args.cache_size * 2**30))
    except (ValueError, OSError) as err:
        print(f"cloudforest-server: error: {err}", file=sys.stderr)
        return 2
    if args.command == "serve":
        import uvicorn

        from . import processes
        from .app import create_app
        from .bakery import Bakery
        from .limits import Limits
        from .lograte import limit_log_rate
        try:
            limits = Limits(max_connections=args.max_connections, idle_timeout=args.idle_timeout,
                            max_pending_bakes=args.max_pending_bakes, log_rate=args.log_rate,
                            origins=tuple(args.allow_origin))
            process = processes.parse_process(args.process)
            sock = processes.inherited(args.fd) if args.fd is not None else None
        except ValueError as err:
            print(f"cloudforest-server: error: {err}", file=sys.stderr)
            return 2
        logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s %(name)s %(levelname)s %(message)s")
        if args.processes > 1 and sock is None:
            try:
                sock = processes.listen(args.host, args.port)
            except OSError as err:
                print(f"cloudforest-server: error: cannot listen on {args.host}:{args.port}: {err}", file=sys.stderr)
                return 2
            print(f"serving world {world.name} ({world.id}) on http://{args.host}:{args.port} with "
                  f"{args.processes} processes (API docs at /docs, cache {cache.root})", flush=True)
            return processes.supervise(_child_args(args, cache.root), args.processes, sock)
        if args.parent_pid is not None:
            from .worker import watch_parent
            watch_parent(args.parent_pid)  # a child of --processes N goes with its parent
        app = create_app(world, cache, Bakery(args.workers), limits, wire=args.wire, process=process)
        # Tiles are already compact binary; per-message deflate cut throughput 12-15x (bench_server).
        # limit_concurrency bounds open connections (503 past it), so file descriptors never run out.
        config = uvicorn.Config(app, host=args.host, port=args.port, log_level=args.log_level, ws_max_size=1 << 20,
                                ws_per_message_deflate=False, limit_concurrency=limits.max_connections + 256)
        limit_log_rate(limits.log_rate, limits.log_burst)
        if sock is not None:  # a child of --processes N: the parent printed the banner
            uvicorn.Server(config).run(sockets=[sock])
            return 0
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


def _child_args(args, cache_root) -> list[str]:
    """The ``serve`` options each child of ``--processes N`` runs with (all but the count)."""
    out = ["--host", args.host, "--port", str(args.port), "--log-level", args.log_level,
           "--cache", str(cache_root), "--cache-size", str(args.cache_size), "--workers", str(args.workers),
           "--max-connections", str(args.max_connections), "--idle-timeout", str(args.idle_timeout),
           "--max-pending-bakes", str(args.max_pending_bakes), "--log-rate", str(args.log_rate),
           "--wire", args.wire, "--parent-pid", str(os.getpid())]
    if args.world:
        out += ["--world", args.world]
    for origin in args.allow_origin:
        out += ["--allow-origin", origin]
    return out


if __name__ == "__main__":
    sys.exit(main())
