"""A websocket fuzz under load: 10,000+ frames over several connections, cameras that keep moving
(bakes started and abandoned), garbage frames, and kill -9 of the bake worker mid-bake, while REST
probes check that every request is answered in time and none with a 5xx."""
import asyncio
import os
import random
import signal
import subprocess
import time

import httpx
import msgpack
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from server_factory import fresh_server, start  # noqa: F401 (fixtures)
from shared.wire import protocol as P
from shared.wire.messages import CameraView

CONNECTIONS = 5
FRAMES_EACH = 2100
PROBE_BOUND_S = 10.0


def bake_workers(pid):
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    return [int(p) for p in out if "spawn_main" in open(f"/proc/{p}/cmdline", "rb").read().decode(errors="ignore")]


def frames(rng):
    """Mostly valid frames (cameras moving over and around the world, have/release, ping), some garbage."""
    for i in range(FRAMES_EACH):
        r = rng.random()
        if r < 0.5:
            pos = (rng.uniform(-400, 400), rng.uniform(1, 60), rng.uniform(-400, 400))
            d = (rng.uniform(-1, 1), rng.uniform(-0.5, 0.1), rng.uniform(-1, 1))
            yield P.make_camera(i, CameraView(pos, d, rng.uniform(30, 90), (640, 480), rng.uniform(80, 700)))
        elif r < 0.7:
            tiles = [[rng.randint(0, 4), rng.randint(-8, 8), rng.randint(-8, 8), rng.choice(["instances", "far"])]
                     for _ in range(rng.randint(1, 50))]
            yield P.pack({"type": rng.choice(["have", "release"]), "tiles": tiles})
        elif r < 0.97:
            yield P.pack({"type": "ping"})
        else:
            b = bytearray(P.pack({"type": "camera", "seq": 1, "position": [0, 2, 0], "direction": [0, 0, 1],
                                  "fov": 60, "viewport": [64, 64], "far": 100}))
            b[rng.randrange(len(b))] = rng.randrange(256)
            yield bytes(b) if rng.random() < 0.5 else msgpack.packb({"type": rng.choice([None, 1, "x"])})


async def client(url, seed, stats):
    rng = random.Random(seed)
    todo = list(frames(rng))
    while todo:
        try:
            async with connect(url, max_size=None, compression=None) as ws:
                await ws.send(P.make_hello("mixed-300"))

                async def drain():
                    async for m in ws:
                        stats["received"] += 1
                reader = asyncio.create_task(drain())
                try:
                    while todo:
                        await ws.send(todo[0])
                        todo.pop(0)
                        stats["sent"] += 1
                        await asyncio.sleep(0.002)
                finally:
                    reader.cancel()
        except ConnectionClosed:
            stats["reconnects"] += 1


async def probe(url, stop, stats):
    async with httpx.AsyncClient(timeout=PROBE_BOUND_S) as c:
        while not stop.is_set():
            for path in ("/api/health", "/api/worlds/mixed-300/tiles/0/1/1"):
                t = time.perf_counter()
                try:
                    r = await c.get(url + path)
                    stats["statuses"].append(r.status_code)
                except httpx.TimeoutException:
                    stats["hung"] += 1
                stats["slowest"] = max(stats["slowest"], time.perf_counter() - t)
            await asyncio.sleep(0.05)


async def killer(server, stop, stats):
    """kill -9 of the bake worker while bakes are pending, twice.

    The moving cameras abandon their bakes within milliseconds, so the killer keeps one
    of its own pending (a far tile over REST, a new tile each time) and kills under it;
    that request must still be answered, with the tile or a JSON 503.
    """
    async with httpx.AsyncClient(timeout=60) as c:
        n = 0
        while not stop.is_set() and stats["kills"] < 2:
            x, z = n % 2 - 1, (n // 2) % 2 - 1
            n += 1
            bake = asyncio.create_task(c.get(server.url + f"/api/worlds/mixed-300/tiles/1/{x}/{z}/far"))
            for _ in range(50):
                await asyncio.sleep(0.1)
                h = (await c.get(server.url + "/api/health")).json()
                pids = bake_workers(server.pid)
                if h["pending_bakes"] and pids:
                    for pid in pids:
                        os.kill(pid, signal.SIGKILL)
                    stats["kills"] += 1
                    break
                if bake.done():
                    break
            r = await bake
            stats["killed_bakes"].append((r.status_code, r.headers.get("content-type", "")))
            await asyncio.sleep(1)


def test_websocket_fuzz_with_moving_cameras_and_a_killed_worker(start):
    server = start(workers=1)
    stats = {"sent": 0, "received": 0, "reconnects": 0, "statuses": [], "hung": 0, "slowest": 0.0, "kills": 0,
             "killed_bakes": []}

    async def main():
        stop = asyncio.Event()
        side = [asyncio.create_task(probe(server.url, stop, stats)), asyncio.create_task(killer(server, stop, stats))]
        await asyncio.wait_for(asyncio.gather(*(client(server.ws_url, s, stats) for s in range(CONNECTIONS))), 150)
        stop.set()
        await asyncio.gather(*side)
        # afterwards: a well-behaved client gets a full set, with far tiles baked on a fresh worker
        async with connect(server.ws_url, max_size=None) as ws:
            await ws.send(P.make_hello("mixed-300"))
            await ws.recv()
            await ws.send(P.make_camera(1, CameraView((0, 2, -140), (0, -0.1, 1), 60, (640, 480), 600)))
            want, got = None, set()
            while want is None or not want <= got:
                m = P.unpack(await asyncio.wait_for(ws.recv(), 60))
                if m["type"] == "tileset":
                    want = {tuple(t[:4]) for t in m["tiles"]}
                elif m["type"] == "tile":
                    got.add((*m["key"], m["kind"]))

    asyncio.run(main())
    print(f"fuzz: {stats['sent']} frames sent, {stats['received']} received, {stats['reconnects']} reconnects, "
          f"{len(stats['statuses'])} probes (slowest {stats['slowest']:.2f} s), {stats['kills']} worker kills")
    assert stats["sent"] >= 10_000
    assert stats["kills"] >= 1, "no bake was pending to kill a worker under"
    # the bakes the worker died under were answered: the tile (baked again) or a JSON 503
    assert all(s == 200 or (s == 503 and "json" in ct) for s, ct in stats["killed_bakes"]), stats["killed_bakes"]
    assert stats["hung"] == 0 and stats["slowest"] < PROBE_BOUND_S
    assert not [s for s in stats["statuses"] if s >= 500] and set(stats["statuses"]) == {200}
    assert server.proc.poll() is None
    assert len(bake_workers(server.pid)) <= 1
    assert httpx.get(server.url + "/api/health", timeout=5).json()["connections"] == 0
