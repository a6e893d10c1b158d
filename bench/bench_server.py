"""cloudforest-server on loopback: cold bake times, streaming throughput and latency, memory.

    .venv/bin/python bench/bench_server.py [--quick] [--clients 1,8,32] [--updates 20] [--workers 1]
        [--scenarios inside,far-only,moving] [--processes N] [--client-procs 2] [--server-root DIR]

Starts a real server (``python -m server.cli serve --world mixed-300``, ``--processes N`` when
given, from the checkout ``--server-root``: another one, e.g. ``git archive main`` unpacked in
/tmp, gives an A/B against an older server with the same clients) as a child process on a free
loopback port with a fresh temporary cache, and measures:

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
   "server CPU" is the server processes' CPU time (all their threads) over the run's wall
   time: 100% is one core (an event loop is one thread; worker threads can add a little).
   Two saturating scenarios: ``inside`` (the path above: near and middle instance tiles and far
   tiles) and ``far-only`` (the same line moved out to z = -310 m, 160 m outside the world, so
   every selected tile is a cached far tile). A third, ``moving``, is a crowd of viewers: each
   client walks the headless fly-through's keyframes (``client/paths/mixed-300.json``, back and
   forth) at ``--speed`` m/s from its own starting point, sends ``--rate`` camera updates a
   second and keeps every tile it gets, so the server sends only what it lacks. Its tile
   latency runs from the camera update whose tileset first listed the tile as missing to the
   tile's arrival; each client's first full set (all clients joining at once) is listed
   apart as the join. The clients of a run are spread over ``--client-procs`` processes
   (spawned, each with its own asyncio loop; a shared start time is the barrier), so they do
   not queue behind each other's decoding in one loop.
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
import multiprocessing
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

from client.camera_path import CameraPath  # noqa: E402
from client.local_server import LocalServer  # noqa: E402
from shared.wire import protocol as P  # noqa: E402
from shared.wire.messages import CameraView  # noqa: E402

WORLD = "mixed-300"
VIEWPORT = (1024, 768)
FOV = 60.0
MiB = 1 << 20


# ---- the server ------------------------------------------------------------------------
def start_server(cache_dir: Path, workers: int, processes: int = 1, root: Path = ROOT,
                 wire: str | None = None) -> LocalServer:
    """A real server on a loopback port, as the tests start one, its log next to the cache; ``root`` is
    the checkout whose ``server`` package runs (another one for an A/B against an older server);
    ``wire`` its --wire (None: the server's default, which an older server needs)."""
    args = ("--processes", str(processes)) if processes > 1 else ()
    args += ("--wire", wire) if wire else ()
    return LocalServer(cache_dir.parent / "server.log", world=WORLD, cache=cache_dir, workers=workers,
                       start_timeout=30, stop_timeout=15, cwd=root, args=args)


def server_pids(pid: int) -> list[int]:
    """The server process and, with --processes, its server children (not the bake workers)."""
    out = [pid]
    for p in descendants(pid):
        try:
            if b"server.cli" in Path(f"/proc/{p}/cmdline").read_bytes():
                out.append(p)
        except OSError:
            pass
    return out


def total_bakes(server: LocalServer, processes: int) -> int:
    """Bakes run by all server processes: /api/health answers for the one process that took the
    connection, so ask on fresh connections until every process has answered."""
    seen: dict[int, int] = {}
    for _ in range(200):
        h = server.health()
        seen[h.get("pid", 0)] = h["bakes"]
        if len(seen) >= processes:
            break
    return sum(seen.values())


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
    """Samples (time, server KiB, children KiB, number of children) every ``interval`` s; "server" sums
    the server processes (one per --processes), "children" the rest (bake workers, resource trackers)."""

    def __init__(self, pid: int, interval: float = 0.1):
        super().__init__(daemon=True)
        self.pid, self.interval = pid, interval
        self.samples: list[tuple[float, int, int, int]] = []
        self.stopped = threading.Event()

    def sample(self) -> tuple[float, int, int, int]:
        servers = server_pids(self.pid)
        kids = [k for k in descendants(self.pid) if k not in servers]
        s = (time.monotonic(), sum(rss_kib(p) for p in servers), sum(rss_kib(k) for k in kids), len(kids))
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
    t = time.monotonic()
    r = client.get(url)
    dt = time.monotonic() - t
    r.raise_for_status()
    return dt, r.content


def cold_bakes(server: LocalServer, quick: bool, processes: int = 1) -> list[tuple]:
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
            bakes0 = total_bakes(server, processes)
            cold, data = timed_get(c, url)
            baked = total_bakes(server, processes) - bakes0
            warm = statistics.median(timed_get(c, url)[0] for _ in range(5))
            rows.append((kind, what, len(data), cold, warm * 1e3, baked))
    return rows


# ---- streaming -------------------------------------------------------------------------
def flight_path(n: int, z: float) -> list[tuple[tuple, tuple]]:
    direction = (0.0, -0.15, 1.0)
    return [((-140.0 + 280.0 * i / max(n - 1, 1), 2.0, z), direction) for i in range(n)]


class Route:
    """The headless fly-through's keyframes (``client/paths/<world>.json``) as a line walked at
    constant speed, back and forth: ``at(s)`` is the (position, direction) ``s`` metres along it."""

    def __init__(self, world: str = WORLD):
        path = CameraPath.load(world)
        self.points, self.targets = path.positions, path.targets
        self.cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.points, axis=0), axis=1))])
        self.length = float(self.cum[-1])

    def at(self, s: float) -> tuple[tuple, tuple]:
        s = s % (2 * self.length)
        s = 2 * self.length - s if s > self.length else s
        i = int(min(np.searchsorted(self.cum, s, side="right") - 1, len(self.points) - 2))
        f = (s - self.cum[i]) / max(self.cum[i + 1] - self.cum[i], 1e-9)
        pos = self.points[i] * (1 - f) + self.points[i + 1] * f
        target = self.targets[i] * (1 - f) + self.targets[i + 1] * f
        return tuple(map(float, pos)), tuple(map(float, target - pos))


class ClientStats:
    def __init__(self):
        self.tile_lat: list[float] = []
        self.set_lat: list[float] = []   # saturating: camera -> last tile of its set; moving: the join
        self.tiles = 0
        self.bytes = 0
        self.kinds: dict[str, int] = {}
        self.updates = 0
        self.errors = 0
        self.timeouts = 0
        self.lost = 0                    # moving: tiles still wanted, never received, at the end

    def to_dict(self) -> dict:
        return dict(self.__dict__)

    @classmethod
    def from_dict(cls, d: dict) -> "ClientStats":
        s = cls()
        s.__dict__.update(d)
        return s


async def hello(ws) -> None:
    await ws.send(P.make_hello(WORLD))
    welcome = P.unpack(await asyncio.wait_for(ws.recv(), 30))
    if welcome.get("type") != "welcome":
        raise RuntimeError(f"no welcome: {welcome}")


def connection(url: str, compression: str | None):
    return connect(url, max_size=None, compression=compression, open_timeout=30, ping_interval=None,
                   close_timeout=5)


async def fly(spec: dict, index: int, stats: ClientStats, start: asyncio.Event, ready: list, deadline: list) -> None:
    """A saturating client: hello, wait for the barrier, then one camera update per path point,
    each after ``release`` of everything held, the next as soon as a set is complete (plus ``think``)."""
    async with connection(spec["url"], spec["compression"]) as ws:
        await hello(ws)
        ready.append(1)
        await start.wait()
        held: set[tuple] = set()
        for i, (pos, direction) in enumerate(spec["path"]):
            if time.monotonic() > deadline[0]:
                break
            seq = i + 1
            if held:  # the server re-sends released tiles: every update streams its full set
                await ws.send(P.make_tiles("release", held))
            t0 = time.monotonic()
            await ws.send(P.make_camera(seq, CameraView(pos, direction, FOV, VIEWPORT, spec["far"])))
            wanted, got = None, set()
            limit = t0 + spec["update_timeout"]
            while wanted is None or not wanted <= got:
                remaining = limit - time.monotonic()
                if remaining <= 0:
                    break
                try:
                    frame = await asyncio.wait_for(ws.recv(), remaining)
                except asyncio.TimeoutError:
                    break
                now = time.monotonic()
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
            stats.set_lat.append(time.monotonic() - t0)
            stats.updates += 1
            held = set(got)
            if spec["think"]:  # a viewer that moves on only so often: latency without saturation
                await asyncio.sleep(spec["think"])


async def walk(spec: dict, index: int, stats: ClientStats, start: asyncio.Event, ready: list, deadline: list) -> None:
    """A moving viewer: joins (its first full set, timed as the join), waits for the barrier, then
    sends ``rate`` camera updates a second while moving ``speed`` m/s along the route from its own
    starting point, and keeps every tile it gets (no release): it is sent only what it lacks.

    Tile latency: from the camera update whose tileset first listed the tile as missing to the
    tile's arrival (a newer update that still lists it does not restart the clock)."""
    route, n = Route(), spec["n_total"]
    offset = route.length * 2 * index / n     # spread over the route, both ways
    phase = (index * 0.618) % 1.0 / spec["rate"]  # updates of different clients not in lockstep
    sent: dict[int, float] = {}
    pending: dict[tuple, float] = {}
    held: set[tuple] = set()
    moving, complete = [False], asyncio.Event()

    async def receive(ws):
        while True:
            frame = await ws.recv()
            now = time.monotonic()
            msg = P.unpack(frame)
            kind = msg.get("type")
            if kind == "tileset":
                since = sent[msg["seq"]]
                wanted = {t: pending.get(t, since) for t in map(tuple, (t[:4] for t in msg["tiles"]))
                          if t not in held}
                pending.clear()
                pending.update(wanted)
            elif kind == "tile":
                t = (*msg["key"], msg["kind"])
                held.add(t)
                since = pending.pop(t, None)
                if since is not None and moving[0]:
                    stats.tile_lat.append(now - since)
                    stats.tiles += 1
                    stats.bytes += len(frame)
                    stats.kinds[msg["kind"]] = stats.kinds.get(msg["kind"], 0) + 1
            elif kind == "error":
                stats.errors += 1
            if not pending and kind in ("tileset", "tile"):
                complete.set()

    def camera(seq: int, s: float) -> bytes:
        pos, direction = route.at(offset + s)
        sent[seq] = time.monotonic()
        return P.make_camera(seq, CameraView(pos, direction, FOV, VIEWPORT, spec["far"]))

    async with connection(spec["url"], spec["compression"]) as ws:
        await hello(ws)
        receiver = asyncio.create_task(receive(ws))
        try:
            t0 = time.monotonic()
            await ws.send(camera(1, 0.0))
            try:
                await asyncio.wait_for(complete.wait(), spec["update_timeout"])
                stats.set_lat.append(time.monotonic() - t0)
            except asyncio.TimeoutError:  # a tile refused (busy, bake_failed): counted, the run goes on
                stats.timeouts += 1
            ready.append(1)
            await start.wait()
            moving[0] = True
            t_begin = deadline[0] - spec["budget"] + phase
            for i in range(1 << 30):
                t_i = t_begin + i / spec["rate"]
                if t_i > deadline[0]:
                    break
                await asyncio.sleep(max(t_i - time.monotonic(), 0.0))
                complete.clear()
                await ws.send(camera(i + 2, spec["speed"] * (t_i - t_begin)))
                stats.updates += 1
            try:  # the last update's tiles may still be on their way
                await asyncio.wait_for(complete.wait(), 2.0)
            except asyncio.TimeoutError:
                pass
            stats.lost += len(pending)
        finally:
            receiver.cancel()
            await asyncio.gather(receiver, return_exceptions=True)


async def client_share(spec: dict, indices: list[int], conn) -> tuple[list[dict], float]:
    """This client process's clients: all connect (and join), then the parent's start time is the
    barrier; returns their stats and the monotonic time the last one finished."""
    client = walk if spec["mode"] == "moving" else fly
    start, ready, deadline = asyncio.Event(), [], [0.0]
    stats = [ClientStats() for _ in indices]
    tasks = [asyncio.create_task(client(spec, i, s, start, ready, deadline)) for i, s in zip(indices, stats)]
    t_connect = time.monotonic()
    while len(ready) < len(indices) and time.monotonic() - t_connect < 120 and not any(t.done() for t in tasks):
        await asyncio.sleep(0.01)
    conn.send(("ready", len(ready)))
    t_start = await asyncio.to_thread(conn.recv)
    deadline[0] = t_start + spec["budget"]
    await asyncio.sleep(max(t_start - time.monotonic(), 0.0))
    start.set()
    results = await asyncio.gather(*tasks, return_exceptions=True)
    for r in results:
        if isinstance(r, BaseException):
            raise r
    return [s.to_dict() for s in stats], time.monotonic()


def client_process(conn, spec: dict, indices: list[int]) -> None:
    """Entry point of one client process (spawned): runs its share, sends back its stats."""
    try:
        conn.send(("done", *asyncio.run(client_share(spec, indices, conn))))
    except BaseException as err:
        conn.send(("failed", f"{type(err).__name__}: {err}"))


def stream_run(spec: dict, n_clients: int, procs: int, cpu_pids=()) -> tuple[list[ClientStats], float, float, float]:
    """``n_clients`` clients, spread over ``procs`` client processes, run ``spec`` together;
    returns their stats, the run's start (monotonic), its wall time, and the CPU time of
    ``cpu_pids`` over the run (from the barrier, after every client has connected and joined)."""
    ctx = multiprocessing.get_context("spawn")
    spec = {**spec, "n_total": n_clients}
    shares = [list(range(n_clients))[i::procs] for i in range(min(procs, n_clients))]
    pipes, workers = [], []
    for share in shares:
        parent, child = ctx.Pipe()
        p = ctx.Process(target=client_process, args=(child, spec, share), daemon=True)
        p.start()
        pipes.append(parent)
        workers.append(p)
    try:
        for pipe in pipes:
            if not pipe.poll(180):
                raise RuntimeError("a client process did not get ready within 180 s")
            msg = pipe.recv()
            if msg[0] != "ready":
                raise RuntimeError(f"client process: {msg}")
        t_start = time.monotonic() + 0.3
        for pipe in pipes:
            pipe.send(t_start)
        cpu0 = sum(cpu_seconds(p) for p in cpu_pids)
        stats, t_end = [], t_start
        for pipe in pipes:
            if not pipe.poll(spec["budget"] + spec["update_timeout"] + 60):
                raise RuntimeError("a client process did not finish")
            msg = pipe.recv()
            if msg[0] != "done":
                raise RuntimeError(f"client process: {msg[1]}")
            stats += [ClientStats.from_dict(d) for d in msg[1]]
            t_end = max(t_end, msg[2])
        cpu = sum(cpu_seconds(p) for p in cpu_pids) - cpu0
    finally:
        for p in workers:
            p.join(10)
            if p.is_alive():
                p.kill()
    return stats, t_start, t_end - t_start, cpu


def frame_costs(sizes=(100_000, 400_000, 4_000_000), n: int = 200) -> list[tuple[int, float, float]]:
    """(payload bytes, us per tile frame packed from a dict as the server did before, us per frame
    from a shared pre-encoded body) for payloads of ``sizes`` bytes, 16 frames kept alive (a send queue)."""
    rows, aid = [], "0123456789abcdef" * 4
    for size in sizes:
        datas = [os.urandom(size) for _ in range(8)]
        bodies = [P.tile_body(aid, d) for d in datas]
        builds = {"dict": lambda i: P.pack({"type": "tile", "seq": i, "key": [1, 2, 3], "kind": "far", "lod": 2,
                                            "distance": 12.34, "asset": aid, "data": datas[i % 8]}),
                  "body": lambda i: P.make_tile(i, (1, 2, 3), "far", 2, 12.34, bodies[i % 8])}
        us = {}
        for name, build in builds.items():
            queue = []
            t = time.perf_counter()
            for i in range(n):
                queue.append(build(i))
                if len(queue) > 16:
                    queue.pop(0)
            us[name] = (time.perf_counter() - t) / n * 1e6
        rows.append((size, us["dict"], us["body"]))
    return rows


def pct(values, q) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


def totals(stats) -> dict:
    """One run's client stats summed: tile and set latencies, tiles, bytes, tiles per kind, updates."""
    return {"tile_lat": [x for s in stats for x in s.tile_lat], "set_lat": [x for s in stats for x in s.set_lat],
            "tiles": sum(s.tiles for s in stats), "bytes": sum(s.bytes for s in stats),
            "inst": sum(s.kinds.get("instances", 0) for s in stats),
            "far": sum(s.kinds.get("far", 0) + s.kinds.get("horizon", 0) for s in stats),
            "updates": sum(s.updates for s in stats)}


# ---- main ------------------------------------------------------------------------------
def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer bakes and updates (about 1.5 minutes)")
    ap.add_argument("--clients", default="1,8,32", help="concurrent client counts (default 1,8,32)")
    ap.add_argument("--updates", type=int, default=None, help="camera updates per flight (default 20, quick 8)")
    ap.add_argument("--far", type=float, default=600.0, help="camera far plane in metres (default 600)")
    ap.add_argument("--workers", type=int, default=1, help="server bake workers (default 1, the server's default)")
    ap.add_argument("--processes", type=int, default=1, help="server processes (serve --processes, default 1)")
    ap.add_argument("--wire", choices=("compact", "exact"), default=None,
                    help="the server's --wire (default: its own default, compact)")
    ap.add_argument("--server-root", type=Path, default=ROOT,
                    help="the checkout whose server runs (default this one; another for an A/B)")
    ap.add_argument("--client-procs", type=int, default=2,
                    help="client processes the clients of a run are spread over (default 2)")
    ap.add_argument("--run-budget", type=float, default=None, help="seconds per streaming run (default 25, quick 10)")
    ap.add_argument("--update-timeout", type=float, default=60.0)
    ap.add_argument("--scenarios", default="inside,far-only,moving")
    ap.add_argument("--compression", choices=("none", "deflate"), default="none")
    ap.add_argument("--think", type=float, default=0.0,
                    help="seconds each client waits after a complete set before its next update (default 0: saturate)")
    ap.add_argument("--speed", type=float, default=10.0, help="moving: viewer speed in m/s (default 10)")
    ap.add_argument("--rate", type=float, default=10.0, help="moving: camera updates per second (default 10)")
    ap.add_argument("--keep-cache", action="store_true", help="leave the temporary cache folder in place")
    args = ap.parse_args()
    updates = args.updates or (8 if args.quick else 20)
    budget = args.run_budget or (10.0 if args.quick else 25.0)
    clients = [int(c) for c in args.clients.split(",")]
    scenarios = [s for s in args.scenarios.split(",") if s]
    compression = None if args.compression == "none" else "deflate"
    paths = {"inside": flight_path(updates, -140.0), "far-only": flight_path(updates, -310.0)}
    for s in scenarios:
        if s not in (*paths, "moving"):
            ap.error(f"unknown scenario {s!r}; expected inside, far-only, moving")
    route = Route()

    def spec(mode: str, path=None, run_budget: float = budget, think: float = 0.0) -> dict:
        return {"mode": mode, "url": server.ws_url, "path": path, "far": args.far, "budget": run_budget,
                "update_timeout": args.update_timeout, "compression": compression, "think": think,
                "speed": args.speed, "rate": args.rate}

    cpu = next((ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
                if ln.startswith("model name")), platform.processor())
    print("$ " + shlex.join([".venv/bin/python", "bench/bench_server.py", *sys.argv[1:]]))
    print(f"\nmachine: {os.cpu_count()} cores ({cpu}), Python {platform.python_version()}, "
          f"websockets {websockets.__version__}; server ({args.server_root}): --world {WORLD} --workers "
          f"{args.workers}{f' --processes {args.processes}' if args.processes > 1 else ''}"
          f"{f' --wire {args.wire}' if args.wire else ''}, fresh cache; "
          f"clients in {args.client_procs} processes on the same machine; load average at start "
          f"{os.getloadavg()[0]:.1f}\n")

    print("### Building a tile frame\n")
    print("Per frame, in this process: the whole dict packed with msgpack per send (the server before) vs "
          "the head packed and joined to the payload's body encoded once (`shared.wire.protocol.make_tile`).\n")
    print("| payload bytes | dict us | shared body us | ratio |")
    print("|---:|---:|---:|---:|")
    for size, old, new in frame_costs():
        print(f"| {size:,} | {old:.0f} | {new:.0f} | {old / new:.2f} |")
    print()

    tmp = Path(tempfile.mkdtemp(prefix="cf-bench-"))
    server = start_server(tmp / "cache", args.workers, args.processes, args.server_root, args.wire)
    sampler = MemorySampler(server.pid)
    sampler.start()
    t_start = time.monotonic()
    try:
        time.sleep(1.0)
        idle = sampler.peak(time.monotonic() - 0.9, time.monotonic())
        mem_rows = [("idle (started, no request yet)", *idle)]

        t = time.monotonic()
        rows = cold_bakes(server, args.quick, args.processes)
        t_bakes = time.monotonic() - t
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
        warm_paths = {**paths, "moving": [route.at(s) for s in np.arange(0.0, route.length, 2.5)]}
        for name in scenarios:
            bakes0 = total_bakes(server, args.processes)
            st, _, wall, _ = stream_run(spec("saturate", warm_paths[name], 180.0), 1, 1)
            warm_notes.append(f"{name}: {wall:.1f} s, {total_bakes(server, args.processes) - bakes0} bakes, "
                              f"{st[0].updates}/{len(warm_paths[name])} updates")
        mem_rows.append(("after the warm-up flights", *sampler.sample()[1:]))

        def measure(name: str, n: int, run_spec: dict):
            bakes0 = total_bakes(server, args.processes)
            stats, t_run, wall, cpu_s = stream_run(run_spec, n, args.client_procs, server_pids(server.pid))
            cpu = cpu_s / wall
            peak = sampler.peak(t_run, time.monotonic())
            mem_rows.append((f"peak during {name}, {n} client{'s' if n > 1 else ''}", *peak))
            return stats, wall, cpu, cpu_s, peak, total_bakes(server, args.processes) - bakes0

        print("### Streaming cached tiles over websockets\n")
        saturating = [s for s in scenarios if s in paths]
        if saturating:
            print(f"Saturating: {updates} camera updates per client along a line (far plane {args.far:g} m, fov "
                  f"{FOV:g}, {VIEWPORT[0]}x{VIEWPORT[1]}), `release` of every held tile before each update so the "
                  f"whole set is streamed again, the next update as soon as a set is complete"
                  f"{f' plus {args.think:g} s' if args.think else ''}; runs stop after {budget:g} s. Warm-up "
                  "(cold far tiles baked): " + "; ".join(warm_notes) + ". CPU ms/tile: the server processes' "
                  "CPU time (all threads) over the run, per tile sent.\n")
            print("| scenario | clients | updates | tiles (inst/far) | tiles/s | MB/s | tile p50 ms | tile p99 ms "
                  "| set p50 ms | set p99 ms | bakes | errors | server CPU | CPU ms/tile | server RSS peak MiB |")
            print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for name in saturating:
            for n in clients:
                stats, wall, cpu, cpu_s, peak, bakes = measure(name, n, spec("saturate", paths[name], think=args.think))
                t = totals(stats)
                tile_lat, set_lat, tiles, nbytes = t["tile_lat"], t["set_lat"], t["tiles"], t["bytes"]
                inst, far, ups = t["inst"], t["far"], t["updates"]
                errs = sum(s.errors + s.timeouts for s in stats)
                print(f"| {name} | {n} | {ups}/{n * updates} | {tiles:,} ({inst:,}/{far:,}) | {tiles / wall:,.0f} | "
                      f"{nbytes / wall / 1e6:.1f} | {pct(tile_lat, 50) * 1e3:.0f} | {pct(tile_lat, 99) * 1e3:.0f} | "
                      f"{pct(set_lat, 50) * 1e3:.0f} | {pct(set_lat, 99) * 1e3:.0f} | {bakes} | {errs} | "
                      f"{cpu:.0%} | {cpu_s / max(tiles, 1) * 1e3:.2f} | {peak[0] / 1024:.0f} |", flush=True)
        print()
        if "moving" in scenarios:
            print(f"Moving viewers: each client walks the headless fly-through's path (client/paths/{WORLD}.json, "
                  f"{route.length:.0f} m, back and forth) at {args.speed:g} m/s from its own starting point, "
                  f"{args.rate:g} camera updates a second (far plane {args.far:g} m), keeps what it gets (no "
                  f"release), so it is sent only the tiles it lacks; {budget:g} s per run after every client has "
                  f"joined. tile = the camera update that first listed a tile missing -> its arrival; join = the "
                  f"first full set of each client, all joining at once; lost = tiles still wanted and not received "
                  f"2 s after the last update. CPU ms/update: the server processes' CPU per camera update.\n")
            print("| clients | updates | tiles (inst/far) | tiles/s | MB/s | tile p50 ms | tile p99 ms | tile max ms "
                  "| join p50 ms | join p99 ms | lost | bakes | errors | server CPU | CPU ms/update |")
            print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
            for n in clients:
                stats, wall, cpu, cpu_s, peak, bakes = measure("moving", n, spec("moving"))
                t = totals(stats)
                tile_lat, join, tiles, nbytes = t["tile_lat"], t["set_lat"], t["tiles"], t["bytes"]
                inst, far, ups = t["inst"], t["far"], t["updates"]
                print(f"| {n} | {ups:,} | {tiles:,} ({inst:,}/{far:,}) | {tiles / wall:,.0f} | "
                      f"{nbytes / wall / 1e6:.1f} | {pct(tile_lat, 50) * 1e3:.0f} | {pct(tile_lat, 99) * 1e3:.0f} | "
                      f"{max(tile_lat, default=float('nan')) * 1e3:.0f} | {pct(join, 50) * 1e3:.0f} | "
                      f"{pct(join, 99) * 1e3:.0f} | {sum(s.lost for s in stats)} | {bakes} | "
                      f"{sum(s.errors for s in stats)} | {cpu:.0%} | {cpu_s / max(ups, 1) * 1e3:.2f} |",
                      flush=True)
            print()

        mem_rows.append(("after the streaming runs", *sampler.sample()[1:]))
        print("### Server memory (VmRSS)\n")
        print("Server: the server process(es), summed. Children: the spawn-started bake worker(s) and "
              "multiprocessing's resource tracker, summed; sampled every 100 ms.\n")
        print("| when | server MiB | children MiB | children |")
        print("|---|---:|---:|---:|")
        for when, srv, kids, nk in mem_rows:
            print(f"| {when} | {srv / 1024:.0f} | {kids / 1024:.0f} | {nk} |")
        h = server.health()
        print(f"\ncache after the run: {h['cache_bytes'] / MiB:.1f} MiB, {total_bakes(server, args.processes)} "
              f"bakes; bench wall time {time.monotonic() - t_start:.0f} s")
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
