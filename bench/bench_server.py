"""cloudforest-server on loopback: cold bake times, streaming throughput and latency, memory.

    .venv/bin/python bench/bench_server.py [--quick] [--clients 1,8,32] [--updates 20] [--workers 1]

Starts a real server (``python -m server.cli serve --world mixed-300``) as a child
process on a free loopback port with a fresh temporary cache, and measures:

1. **Cold bake time per asset kind** over REST: the first GET of each species' ``model``,
   ``coarse`` cloud and full ``cloud`` (ids from ``/api/worlds/mixed-300/species``), of
   the far tile 1/0/0 and of the horizon tile 2/0/0 (each a real bake: the server's bake
   counter is checked), then the warm GET (median of 5, served from the disk cache with
   its checksum verified). ``--quick`` bakes the first species' model and full cloud only
   (the far tiles need every species' coarse cloud, so those are always baked).
   An instance tile (0/0/0) is listed for comparison: it is never cached, always computed.
2. **Streaming** of cached tiles to 1, 8 and 32 concurrent websocket clients. One client
   first flies the path once so every far tile on it is baked (the warm-up). Then all
   clients of a run connect, say hello and start together (a barrier) and fly the same
   path of ``--updates`` camera positions (z = -140 m, x from -140 to 140 m, looking +z and
   slightly down, far plane ``--far`` 600 m so far tiles are included; mixed-300 has no
   horizon tiles within 600 m). Before each camera update after the first, a client sends
   ``release`` for every tile it holds, so the server streams the whole set again
   (otherwise it skips what the client has): each update measures a full set from the
   cache. The next update is sent as soon as a set is complete (no think time; ``--think S``
   makes each client wait S seconds after each complete set, a viewer that moves on less often), so the
   server is saturated: the numbers are a capacity, not a frame budget.
   Tile latency = camera update sent -> that tile received (every tile); set latency =
   camera update sent -> the last tile of its set received. Throughput counts tile frames
   (msgpack bytes as received) over the wall time of the run, all clients together.
   The server's bake counter must not move during a run ("bakes" column): the tiles are
   served from the cache (instance tiles are computed per request, by design).
   "server CPU" is the server process's CPU time (all its threads) over the run's wall
   time: 100% is one core (its event loop is one thread; worker threads can add a little).
   Two scenarios: ``inside`` (the path above: near and middle instance tiles and far
   tiles) and ``far-only`` (the same line moved out to z = -310 m, 160 m outside the world, so
   every selected tile is a cached far tile).
3. **Memory**: VmRSS of the server process and, separately, of its child processes (the
   spawn-started bake workers and multiprocessing's resource tracker), from /proc, sampled
   every 100 ms by a thread: idle (before any request), after the cold bakes, after the
   warm-up, and the peak of each streaming run.

Everything is bounded: each run stops after ``--run-budget`` seconds (a client finishes
the update it is on and stops; updates flown are listed), each update waits at most
``--update-timeout`` seconds, and requests go to 127.0.0.1 only. Clients and server share
the machine's cores, so on a small machine the clients' own decoding competes with the
server. Websocket frames are sent uncompressed (``--compression none``, the default):
permessage-deflate, which websockets clients negotiate by default, compresses every
frame on the server; pass ``--compression deflate`` to measure that.
"""
from __future__ import annotations

import argparse
import asyncio
import os
import platform
import shlex
import shutil
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import websockets  # noqa: E402
from websockets.asyncio.client import connect  # noqa: E402

from client.local_server import LocalServer  # noqa: E402
from shared.wire import protocol as P  # noqa: E402
from shared.wire.messages import CameraView  # noqa: E402

WORLD = "mixed-300"
VIEWPORT = (1024, 768)
FOV = 60.0
MiB = 1 << 20


# ---- the server ------------------------------------------------------------------------
def start_server(cache_dir: Path, workers: int) -> LocalServer:
    """A real server on a loopback port, as the tests start one, its log next to the cache."""
    return LocalServer(cache_dir.parent / "server.log", world=WORLD, cache=cache_dir, workers=workers,
                       start_timeout=30, stop_timeout=15, cwd=ROOT)


# ---- memory ----------------------------------------------------------------------------
def rss_kib(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        pass
    return 0


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process (its threads included), from /proc/PID/stat."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except (FileNotFoundError, ProcessLookupError):
        return 0.0
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        for task in Path(f"/proc/{p}/task").glob("*"):
            try:
                kids = [int(c) for c in (task / "children").read_text().split()]
            except (FileNotFoundError, ProcessLookupError, PermissionError):
                continue
            out.extend(kids)
            todo.extend(kids)
    return out


class MemorySampler(threading.Thread):
    """Samples (time, server KiB, children KiB, number of children) every ``interval`` s."""

    def __init__(self, pid: int, interval: float = 0.1):
        super().__init__(daemon=True)
        self.pid, self.interval = pid, interval
        self.samples: list[tuple[float, int, int, int]] = []
        self.stopped = threading.Event()

    def sample(self) -> tuple[float, int, int, int]:
        kids = descendants(self.pid)
        s = (time.perf_counter(), rss_kib(self.pid), sum(rss_kib(k) for k in kids), len(kids))
        self.samples.append(s)
        return s

    def run(self) -> None:
        while not self.stopped.wait(self.interval):
            self.sample()

    def peak(self, t0: float, t1: float) -> tuple[int, int, int]:
        window = [s for s in self.samples if t0 <= s[0] <= t1] or [self.sample()]
        return max(s[1] for s in window), max(s[2] for s in window), max(s[3] for s in window)


# ---- REST: cold and warm bakes -----------------------------------------------------------
def timed_get(client: httpx.Client, url: str) -> tuple[float, bytes]:
    t = time.perf_counter()
    r = client.get(url)
    dt = time.perf_counter() - t
    r.raise_for_status()
    return dt, r.content


def cold_bakes(server: LocalServer, quick: bool) -> list[tuple]:
    rows = []
    with httpx.Client(base_url=server.url, timeout=600) as c:
        species = c.get(f"/api/worlds/{WORLD}/species").json()
        jobs = []
        for i, s in enumerate(species):
            if not quick or i == 0:
                jobs.append(("model", s["name"], f"/api/assets/{s['model']}"))
            jobs.append(("coarse", s["name"], f"/api/assets/{s['coarse']}"))
            if not quick or i == 0:
                jobs.append(("cloud", s["name"], f"/api/assets/{s['cloud']}"))
        jobs.append(("far", "tile 1/0/0", f"/api/worlds/{WORLD}/tiles/1/0/0/far"))
        jobs.append(("horizon", "tile 2/0/0", f"/api/worlds/{WORLD}/tiles/2/0/0/horizon"))
        jobs.append(("instances", "tile 0/0/0 (never cached)", f"/api/worlds/{WORLD}/tiles/0/0/0"))
        for kind, what, url in jobs:
            bakes0 = server.health()["bakes"]
            cold, data = timed_get(c, url)
            baked = server.health()["bakes"] - bakes0
            warm = statistics.median(timed_get(c, url)[0] for _ in range(5))
            rows.append((kind, what, len(data), cold, warm * 1e3, baked))
    return rows


# ---- streaming -------------------------------------------------------------------------
def flight_path(n: int, z: float) -> list[tuple[tuple, tuple]]:
    direction = (0.0, -0.15, 1.0)
    return [((-140.0 + 280.0 * i / max(n - 1, 1), 2.0, z), direction) for i in range(n)]


class ClientStats:
    def __init__(self):
        self.tile_lat: list[float] = []
        self.set_lat: list[float] = []
        self.tiles = 0
        self.bytes = 0
        self.kinds: dict[str, int] = {}
        self.updates = 0
        self.errors = 0
        self.timeouts = 0


async def fly(url: str, path, far: float, stats: ClientStats, start: asyncio.Event, ready: list,
              deadline: list, update_timeout: float, compression: str | None, think: float = 0.0) -> None:
    """One client: hello, wait for the barrier, then one camera update per path point.

    ``deadline`` is a one-element list, set when the barrier opens.
    """
    async with connect(url, max_size=None, compression=compression, open_timeout=30,
                       ping_interval=None, close_timeout=5) as ws:
        await ws.send(P.make_hello(WORLD))
        welcome = P.unpack(await asyncio.wait_for(ws.recv(), 30))
        if welcome.get("type") != "welcome":
            raise RuntimeError(f"no welcome: {welcome}")
        ready.append(1)
        await start.wait()
        held: set[tuple] = set()
        for i, (pos, direction) in enumerate(path):
            if time.perf_counter() > deadline[0]:
                break
            seq = i + 1
            if held:  # the server re-sends released tiles: every update streams its full set
                await ws.send(P.make_tiles("release", held))
            t0 = time.perf_counter()
            await ws.send(P.make_camera(seq, CameraView(pos, direction, FOV, VIEWPORT, far)))
            wanted, got = None, set()
            limit = t0 + update_timeout
            while wanted is None or not wanted <= got:
                remaining = limit - time.perf_counter()
                if remaining <= 0:
                    break
                try:
                    frame = await asyncio.wait_for(ws.recv(), remaining)
                except asyncio.TimeoutError:
                    break
                now = time.perf_counter()
                msg = P.unpack(frame)
                kind = msg.get("type")
                if kind == "tileset" and msg["seq"] == seq:
                    wanted = {(t[0], t[1], t[2], t[3]) for t in msg["tiles"]}
                elif kind == "tile" and msg["seq"] == seq:
                    got.add((*msg["key"], msg["kind"]))
                    stats.tile_lat.append(now - t0)
                    stats.tiles += 1
                    stats.bytes += len(frame)
                    stats.kinds[msg["kind"]] = stats.kinds.get(msg["kind"], 0) + 1
                elif kind == "error":
                    stats.errors += 1
            if wanted is None or not wanted <= got:
                stats.timeouts += 1
                break
            stats.set_lat.append(time.perf_counter() - t0)
            stats.updates += 1
            held = set(got)
            if think:  # a viewer that moves on only so often: latency without saturation
                await asyncio.sleep(think)


async def stream_run(url: str, n_clients: int, path, far: float, budget: float, update_timeout: float,
                     compression: str | None, think: float = 0.0) -> tuple[list[ClientStats], float]:
    """``n_clients`` clients fly ``path`` together; returns their stats and the run's wall time."""
    start, ready, deadline = asyncio.Event(), [], [0.0]
    stats = [ClientStats() for _ in range(n_clients)]
    tasks = [asyncio.create_task(fly(url, path, far, s, start, ready, deadline, update_timeout, compression, think))
             for s in stats]
    t_connect = time.perf_counter()
    while len(ready) < n_clients and time.perf_counter() - t_connect < 60 and not any(t.done() for t in tasks):
        await asyncio.sleep(0.01)
    t0 = time.perf_counter()
    deadline[0] = t0 + budget
    start.set()
    results = await asyncio.gather(*tasks, return_exceptions=True)
    wall = time.perf_counter() - t0
    for r in results:
        if isinstance(r, BaseException):
            raise r
    return stats, wall


def pct(values, q) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


# ---- main ------------------------------------------------------------------------------
def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer bakes and updates (about 1.5 minutes)")
    ap.add_argument("--clients", default="1,8,32", help="concurrent client counts (default 1,8,32)")
    ap.add_argument("--updates", type=int, default=None, help="camera updates per flight (default 20, quick 8)")
    ap.add_argument("--far", type=float, default=600.0, help="camera far plane in metres (default 600)")
    ap.add_argument("--workers", type=int, default=1, help="server bake workers (default 1, the server's default)")
    ap.add_argument("--run-budget", type=float, default=None, help="seconds per streaming run (default 25, quick 10)")
    ap.add_argument("--update-timeout", type=float, default=60.0)
    ap.add_argument("--scenarios", default="inside,far-only")
    ap.add_argument("--compression", choices=("none", "deflate"), default="none")
    ap.add_argument("--think", type=float, default=0.0,
                    help="seconds each client waits after a complete set before its next update (default 0: saturate)")
    ap.add_argument("--keep-cache", action="store_true", help="leave the temporary cache folder in place")
    args = ap.parse_args()
    updates = args.updates or (8 if args.quick else 20)
    budget = args.run_budget or (10.0 if args.quick else 25.0)
    clients = [int(c) for c in args.clients.split(",")]
    scenarios = [s for s in args.scenarios.split(",") if s]
    compression = None if args.compression == "none" else "deflate"
    paths = {"inside": flight_path(updates, -140.0), "far-only": flight_path(updates, -310.0)}
    for s in scenarios:
        if s not in paths:
            ap.error(f"unknown scenario {s!r}; expected inside, far-only")

    cpu = next((ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
                if ln.startswith("model name")), platform.processor())
    print("$ " + shlex.join([".venv/bin/python", "bench/bench_server.py", *sys.argv[1:]]))
    print(f"\nmachine: {os.cpu_count()} cores ({cpu}), Python {platform.python_version()}, "
          f"websockets {websockets.__version__}; server: --world {WORLD} --workers {args.workers}, "
          f"fresh cache; clients in one asyncio process on the same machine; load average at start "
          f"{os.getloadavg()[0]:.1f}\n")

    tmp = Path(tempfile.mkdtemp(prefix="cf-bench-"))
    server = start_server(tmp / "cache", args.workers)
    sampler = MemorySampler(server.pid)
    sampler.start()
    t_start = time.perf_counter()
    try:
        time.sleep(1.0)
        idle = sampler.peak(time.perf_counter() - 0.9, time.perf_counter())
        mem_rows = [("idle (started, no request yet)", *idle)]

        t = time.perf_counter()
        rows = cold_bakes(server, args.quick)
        t_bakes = time.perf_counter() - t
        mem_rows.append(("after the cold bakes", *sampler.sample()[1:]))
        print("### Cold bake and warm GET per asset kind (REST)\n")
        print(f"{len(rows) - 1} GETs that bake, one at a time, in {t_bakes:.0f} s. cold = first GET (bake + "
              f"store + send); warm = median of 5 GETs from the disk cache. baked = bakes the cold GET ran "
              f"(server counter).\n")
        print("| kind | asset | bytes | cold s | warm ms | baked |")
        print("|---|---|---:|---:|---:|---:|")
        for kind, what, n, cold, warm, baked in rows:
            print(f"| {kind} | {what} | {n:,} | {cold:.2f} | {warm:.1f} | {baked} |")
        print()

        # warm-up: one client flies each path once, baking the far tiles on it
        warm_notes = []
        for name in scenarios:
            bakes0 = server.health()["bakes"]
            st, wall = asyncio.run(stream_run(server.ws_url, 1, paths[name], args.far, 180.0,
                                              args.update_timeout, compression))
            warm_notes.append(f"{name}: {wall:.1f} s, {server.health()['bakes'] - bakes0} bakes, "
                              f"{st[0].updates}/{updates} updates")
        mem_rows.append(("after the warm-up flights", *sampler.sample()[1:]))

        print("### Streaming cached tiles over websockets\n")
        print(f"{updates} camera updates per client along a line (far plane {args.far:g} m, fov {FOV:g}, "
              f"{VIEWPORT[0]}x{VIEWPORT[1]}), `release` of every held tile before each update so the whole "
              f"set is streamed again; runs stop after {budget:g} s. Warm-up (cold far tiles baked): "
              + "; ".join(warm_notes) + ".\n")
        print("| scenario | clients | updates | tiles (inst/far) | tiles/s | MB/s | tile p50 ms | tile p99 ms "
              "| set p50 ms | set p99 ms | bakes | errors | server CPU | server RSS peak MiB |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for name in scenarios:
            for n in clients:
                bakes0 = server.health()["bakes"]
                t0, cpu0 = time.perf_counter(), cpu_seconds(server.pid)
                stats, wall = asyncio.run(stream_run(server.ws_url, n, paths[name], args.far, budget,
                                                     args.update_timeout, compression, args.think))
                cpu = (cpu_seconds(server.pid) - cpu0) / (time.perf_counter() - t0)
                peak = sampler.peak(t0, time.perf_counter())
                mem_rows.append((f"peak during {name}, {n} client{'s' if n > 1 else ''}", *peak))
                bakes = server.health()["bakes"] - bakes0
                tile_lat = [x for s in stats for x in s.tile_lat]
                set_lat = [x for s in stats for x in s.set_lat]
                tiles = sum(s.tiles for s in stats)
                nbytes = sum(s.bytes for s in stats)
                inst = sum(s.kinds.get("instances", 0) for s in stats)
                far = sum(s.kinds.get("far", 0) + s.kinds.get("horizon", 0) for s in stats)
                ups = sum(s.updates for s in stats)
                errs = sum(s.errors + s.timeouts for s in stats)
                print(f"| {name} | {n} | {ups}/{n * updates} | {tiles:,} ({inst:,}/{far:,}) | {tiles / wall:,.0f} | "
                      f"{nbytes / wall / 1e6:.1f} | {pct(tile_lat, 50) * 1e3:.0f} | {pct(tile_lat, 99) * 1e3:.0f} | "
                      f"{pct(set_lat, 50) * 1e3:.0f} | {pct(set_lat, 99) * 1e3:.0f} | {bakes} | {errs} | "
                      f"{cpu:.0%} | {peak[0] / 1024:.0f} |", flush=True)
        print()

        mem_rows.append(("after the streaming runs", *sampler.sample()[1:]))
        print("### Server memory (VmRSS)\n")
        print("Children: the spawn-started bake worker(s) and multiprocessing's resource tracker, "
              "summed; sampled every 100 ms.\n")
        print("| when | server MiB | children MiB | children |")
        print("|---|---:|---:|---:|")
        for when, srv, kids, nk in mem_rows:
            print(f"| {when} | {srv / 1024:.0f} | {kids / 1024:.0f} | {nk} |")
        h = server.health()
        print(f"\ncache after the run: {h['cache_bytes'] / MiB:.1f} MiB, {h['bakes']} bakes; "
              f"bench wall time {time.perf_counter() - t_start:.0f} s")
    finally:
        sampler.stopped.set()
        server.stop()
        if args.keep_cache:
            print(f"cache kept in {tmp}")
        else:
            shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
