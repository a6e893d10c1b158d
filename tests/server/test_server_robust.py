"""Regression tests for a server that survives its users (issue 12), each against a real server."""
import asyncio
import os
import signal
import socket
import time

import httpx
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from server_factory import children, fresh_server, kill_and_outlived, start  # noqa: F401 (fixtures)
from shared.wire import protocol as P
from shared.wire.messages import CameraView, TileRef


FAR_VIEW = ((0.0, 2.0, -310.0), (0.0, -0.1, 1.0), 600.0)  # outside the world: far tiles only, bakes at once
NEAR_VIEW = ((100.0, 2.0, 100.0), (0.0, -0.2, 1.0), 100.0)  # instance tiles only


def hello(ws, world="mixed-300", have=()):
    ws.send(P.make_hello(world, have))
    msg = P.unpack(ws.recv(timeout=30))
    assert msg["type"] == "welcome", msg
    return msg


def camera(ws, seq, view):
    pos, d, far = view
    ws.send(P.make_camera(seq, CameraView(pos, d, 60.0, (640, 480), far)))


def workers_of(pid):
    """The bake worker processes of a server (spawned multiprocessing children, not the resource tracker)."""
    out = []
    for p in children(pid):
        try:
            cmd = open(f"/proc/{p}/cmdline", "rb").read().decode(errors="ignore")
        except OSError:
            continue
        if "spawn_main" in cmd:
            out.append(p)
    return out


def test_a_moving_camera_does_not_cancel_a_bake_another_session_waits_for(fresh_server):
    """Issue 12.1: a second session waiting on the first one's bake gets all its tiles."""
    with connect(fresh_server.ws_url, max_size=None) as a, connect(fresh_server.ws_url, max_size=None) as b:
        hello(a)
        hello(b)
        camera(a, 1, FAR_VIEW)
        time.sleep(0.2)
        camera(b, 1, FAR_VIEW)
        time.sleep(0.5)
        camera(a, 2, NEAR_VIEW)  # cancels a's producer, which started the bakes b waits for
        tileset, got, errors = None, set(), []
        deadline = time.time() + 90
        while time.time() < deadline:
            msg = P.unpack(b.recv(timeout=60))
            if msg["type"] == "tileset":
                tileset = {tuple(t[:4]) for t in msg["tiles"]}
            elif msg["type"] == "tile":
                got.add((*msg["key"], msg["kind"]))
            elif msg["type"] == "error":
                errors.append(msg)
            if tileset is not None and tileset <= got:
                break
        assert not errors, errors
        assert tileset and tileset <= got, f"{len(tileset - got)} of {len(tileset)} tiles never came"
    with httpx.Client(timeout=60) as c:  # REST waiters are not hurt either
        assert c.get(fresh_server.url + "/api/worlds/mixed-300/tiles/1/0/0/far").status_code == 200


def test_worker_killed_after_cancelled_bakes_leaves_no_asset_hanging(start):
    """Issue 12.2: queued bakes cancelled, then kill -9 of the worker: later requests are answered."""
    s = start(workers=1)
    sp = httpx.get(s.url + "/api/worlds/mixed-300/species").json()

    async def main():
        async with httpx.AsyncClient(timeout=120) as c:
            clouds = [asyncio.create_task(c.get(s.url + f"/api/assets/{x['cloud']}")) for x in sp]
            ws = await asyncio.to_thread(connect, s.ws_url, max_size=None)
            await asyncio.to_thread(hello, ws)
            await asyncio.to_thread(camera, ws, 1, FAR_VIEW)
            await asyncio.sleep(0.5)
            await asyncio.to_thread(camera, ws, 2, NEAR_VIEW)  # its queued far bakes are cancelled
            models = [asyncio.create_task(c.get(s.url + f"/api/assets/{x['model']}")) for x in sp[:3]]
            deadline = time.time() + 30
            while not workers_of(s.pid) and time.time() < deadline:
                await asyncio.sleep(0.1)
            await asyncio.sleep(0.3)
            for pid in workers_of(s.pid):
                os.kill(pid, signal.SIGKILL)
            done = await asyncio.wait_for(asyncio.gather(*clouds, *models), 60)
            ws.close()
            return done

    answers = asyncio.run(main())
    assert all(r.status_code in (200, 503) for r in answers), [r.status_code for r in answers]
    again = [httpx.get(s.url + f"/api/assets/{x['model']}", timeout=60) for x in sp[:3]]
    assert all(r.status_code == 200 for r in again)
    assert len(workers_of(s.pid)) <= 1, "a dead pool's worker survived"


def test_bake_workers_exit_when_the_server_is_killed(start):
    """Issue 12.2: kill -9 of the server leaves no bake worker behind."""
    s = start(workers=2)
    sp = httpx.get(s.url + "/api/worlds/mixed-300/species").json()
    assert httpx.get(s.url + f"/api/assets/{sp[4]['model']}", timeout=60).status_code == 200
    kids = children(s.pid)
    assert workers_of(s.pid)
    assert not kill_and_outlived(s, kids, 10), "children outlived the server"


def test_session_that_stops_reading_pings_and_leaves_is_freed(server):
    """Issue 12.3: a full send queue, a ping, a vanished client: the session ends."""
    before = server.health()["connections"]
    sock = socket.create_connection(("127.0.0.1", server.port))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # a tiny window: the server's sends block soon
    ws = connect(server.ws_url, sock=sock, max_size=None, max_queue=1)
    hello(ws, world="forest-1000")
    for seq in range(1, 41):  # each camera queues a tileset and a few tiles before the next cancels them
        camera(ws, seq, ((5.0 * seq, 2.0, 0.0), (0.0, -0.2, 1.0), 150.0))
        time.sleep(0.05)
    time.sleep(2)  # the server fills its queue of 16 frames and the socket buffers
    for _ in range(2000):  # pongs the client never reads: the queue is full by the last of them
        ws.send(P.pack({"type": "ping"}))
    time.sleep(0.5)
    ws.socket.shutdown(socket.SHUT_RDWR)
    ws.socket.close()
    deadline = time.time() + 20
    while server.health()["connections"] > before and time.time() < deadline:
        time.sleep(0.2)
    assert server.health()["connections"] == before, "the session outlived its client"


@pytest.mark.parametrize("path", ["/api/worlds/mixed-300/tiles/16/0/0/far", "/api/worlds/endless/tiles/5/0/0/horizon",
                                  "/api/worlds/endless/tiles/0/20000000/0",
                                  "/api/worlds/endless/tiles/0/20000000/0/far"])
def test_levels_and_coordinates_beyond_the_bounds_are_400_at_once(server, path):
    """Issues 12.4 and 12.5: no unbounded bake, no 500 or 503 for absurd coordinates."""
    t = time.time()
    r = httpx.get(server.url + path, timeout=10)
    assert r.status_code == 400 and r.json()["error"] == "bad_request", r.text
    assert time.time() - t < 2


def test_coordinates_in_range_but_beyond_placement_are_404(server):
    r = httpx.get(server.url + "/api/worlds/endless/tiles/4/16000000/0/far", timeout=10)
    assert r.status_code == 404 and r.json()["error"] == "not_found"


def test_species_assets_are_known_right_after_a_restart(start, tmp_path):
    """Issue 12.6: no /species call needed before a cached cloud, its atlas or a model is served."""
    s = start()
    sp = httpx.get(s.url + "/api/worlds/mixed-300/species").json()
    assert httpx.get(s.url + f"/api/assets/{sp[4]['coarse']}", timeout=60).status_code == 200
    s = start(cache=tmp_path / "cache")
    r = httpx.get(s.url + f"/api/assets/{sp[4]['coarse']}", timeout=60)
    assert r.status_code == 200 and r.headers["content-type"] == "application/x-cloudforest-cloud"
    assert httpx.get(s.url + f"/api/assets/{sp[4]['coarse']}/atlas.png", timeout=60).status_code == 200
    assert httpx.get(s.url + f"/api/assets/{sp[3]['model']}", timeout=60).status_code == 200


def test_connection_limit_idle_timeout_and_have_cap(start):
    """Issue 12.7: each bound refused with its documented error."""
    s = start("--max-connections", "2", "--idle-timeout", "1.5")
    with connect(s.ws_url) as a, connect(s.ws_url) as b:
        hello(a)
        hello(b)
        with connect(s.ws_url) as c:
            assert P.unpack(c.recv(timeout=10))["code"] == "too_many_connections"
            with pytest.raises(Exception):
                c.recv(timeout=10)
            assert c.close_code == P.CLOSE_TRY_LATER
        with pytest.raises(Exception):  # a and b say nothing: closed for idling
            while True:
                a.recv(timeout=10)
        assert a.close_code == P.CLOSE_IDLE


def test_have_set_is_capped(server):
    with connect(server.ws_url, max_size=None) as ws:
        hello(ws)
        n = 0
        while n <= P.MAX_HAVE:
            ws.send(P.make_tiles("have", [TileRef(0, n + i, 0, "instances") for i in range(2000)]))
            n += 2000
        ws.send(P.pack({"type": "ping"}))
        codes = []
        while "pong" not in codes:
            msg = P.unpack(ws.recv(timeout=10))
            codes.append(msg.get("code", msg["type"]))
        assert "have_full" in codes


def test_pending_bakes_are_bounded_with_busy(start):
    s = start("--max-pending-bakes", "1")
    sp = httpx.get(s.url + "/api/worlds/mixed-300/species").json()

    async def main():
        async with httpx.AsyncClient(timeout=120) as c:
            return await asyncio.gather(*(c.get(s.url + f"/api/assets/{x['cloud']}") for x in sp[:3]))

    answers = asyncio.run(main())
    busy = [r for r in answers if r.status_code == 503]
    assert busy and all(r.json()["error"] == "busy" and r.headers["retry-after"] for r in busy)
    assert any(r.status_code == 200 for r in answers)


def test_log_rate_is_bounded():
    import logging

    from server.lograte import RateLimitFilter
    f = RateLimitFilter(rate=10, burst=20)
    rec = logging.LogRecord("x", logging.INFO, __file__, 1, "line", None, None)
    passed = sum(f.filter(rec) for _ in range(10_000))
    assert 20 <= passed <= 25 and f.dropped > 9000


def test_png_and_glb_encoding_leave_the_event_loop_free(server):
    """Issue 12.8: /api/health stays fast while two clients fetch atlases and glTF."""
    sp = httpx.get(server.url + "/api/worlds/mixed-300/species").json()
    cloud = sp[2]["cloud"]
    assert httpx.get(server.url + f"/api/assets/{cloud}", timeout=120).status_code == 200

    async def main():
        stop = time.time() + 4
        lat = []

        async def fetch(c, path):
            while time.time() < stop:
                await c.get(server.url + path)

        async def probe(c):
            while time.time() < stop:
                t = time.perf_counter()
                await c.get(server.url + "/api/health")
                lat.append(time.perf_counter() - t)
                await asyncio.sleep(0.02)

        async with httpx.AsyncClient(timeout=30) as c:
            await asyncio.gather(fetch(c, f"/api/assets/{cloud}/atlas.png"), fetch(c, f"/api/assets/{cloud}/cloud.glb"),
                                 probe(c))
        return sorted(lat)

    lat = asyncio.run(main())
    assert lat[len(lat) // 2] < 0.1, f"health p50 {lat[len(lat) // 2] * 1e3:.0f} ms"


def test_http_contract_errors_head_and_etags(server):
    """Issue 12.9 and 15.3: JSON errors for every route, HEAD, RFC 9110 If-None-Match, cache headers."""
    with httpx.Client(base_url=server.url, timeout=60) as c:
        r = c.get("/no/such/route")
        assert r.status_code == 404 and r.json()["error"] == "not_found" and r.json()["detail"]
        r = c.post("/api/health")
        assert r.status_code == 405 and r.json()["error"] == "method_not_allowed" and "GET" in r.headers["allow"]
        h = c.head("/api/health")
        assert h.status_code == 200 and not h.content
        sp = c.get("/api/worlds/mixed-300/species").json()
        aid = sp[0]["coarse"]
        assert c.get(f"/api/assets/{aid}").status_code == 200
        for inm in ("*", f'"x", "{aid}"', f'W/"{aid}"'):
            assert c.get(f"/api/assets/{aid}", headers={"If-None-Match": inm}).status_code == 304, inm
        assert c.get(f"/api/assets/{aid}", headers={"If-None-Match": '"other"'}).status_code == 200
        world_id = c.get("/api/worlds/mixed-300").json()["id"]
        by_name = c.get("/api/worlds/mixed-300/tiles/0/0/0")
        by_id = c.get(f"/api/worlds/{world_id}/tiles/0/0/0")
        assert by_name.headers["cache-control"] == "no-cache"
        assert "immutable" in by_id.headers["cache-control"] and by_id.content == by_name.content
        for path in ("/api/worlds/mixed-300/tiles/0/0/0/far", f"/api/worlds/{world_id}/tiles/0/0/0/far"):
            r = c.get(path)
            assert r.status_code == 200 and r.headers["etag"]
        assert "immutable" in r.headers["cache-control"]


def test_unexpected_errors_are_json_500():
    import tempfile

    from server.app import create_app
    from server.bakery import Bakery
    from server.cache import AssetCache
    from shared.world.spec import load_world
    app = create_app(load_world("mixed-300"), AssetCache(tempfile.mkdtemp()), Bakery(1))

    @app.get("/boom")
    async def boom():
        raise ZeroDivisionError("a bug")

    async def main():
        transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
        async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
            return await c.get("/boom")

    r = asyncio.run(main())
    assert r.status_code == 500 and r.json()["error"] == "internal"


def test_ws_checks_origin(start):
    s = start("--allow-origin", "http://viewer.example")
    for origin in (None, f"http://127.0.0.1:{s.port}", "http://viewer.example"):
        with connect(s.ws_url, origin=origin) as ws:
            hello(ws)
    with pytest.raises(InvalidStatus) as err:
        connect(s.ws_url, origin="http://evil.example")
    assert err.value.response.status_code == 403


def test_a_session_whose_client_stopped_reading_ends_when_it_goes():
    """Issue 12.3, deterministic: sends that never finish (a client not reading), 40 pings
    (more than the send queue holds), then the client goes: the session ends and frees its state."""
    import tempfile

    from server.bakery import Bakery
    from server.cache import AssetCache
    from server.forest import Forest
    from server.stream import Session
    from shared.world.spec import load_world

    class StuckSocket:
        def __init__(self):
            self.inbox = asyncio.Queue()
            self.sent = 0

        async def accept(self):
            pass

        async def send_bytes(self, data):
            self.sent += 1
            if self.sent > 1:  # the welcome goes out; then the client's window is full for good
                await asyncio.Event().wait()

        async def receive(self):
            return await self.inbox.get()

        async def close(self, code=1000):
            pass

    async def main():
        w = load_world("mixed-300")
        ws = StuckSocket()
        session = Session(ws, Forest(w, AssetCache(tempfile.mkdtemp()), Bakery(1)), {"connections": 1})
        for frame in [P.make_hello("mixed-300")] + [P.pack({"type": "ping"})] * 40:
            ws.inbox.put_nowait({"type": "websocket.receive", "bytes": frame})
        ws.inbox.put_nowait({"type": "websocket.disconnect", "code": 1006})
        await asyncio.wait_for(session.run(), 10)
        return session

    session = asyncio.run(main())
    assert not session.have and session.producer is None
