"""``serve --processes N``: several server processes behind one port, against a real server."""
import subprocess
import sys
import time
from contextlib import ExitStack

import httpx
from server_factory import alive, descendants, kill_and_outlived, start  # noqa: F401 (start: a fixture)
from websockets.sync.client import connect

from shared.wire import protocol as P
from shared.wire.messages import CameraView

# 90 m outside the world, 110 m of view at 7680 x 4320, where slices start at 292 m: far tiles only
FAR_VIEW = ((0.0, 2.0, -240.0), (0.0, -0.1, 1.0), 110.0, (7680, 4320))
# instance tiles only, no bake: 44 m of view lies inside the near ring (45 m), and at 3840x2160 the
# slices start at 146 m, so no tile of it reaches their band
NEAR_VIEW = ((0.0, 2.0, 0.0), (0.0, -0.2, 1.0), 44.0, (3840, 2160))


def healths(url, processes, tries=200):
    """/api/health of every process (each request on a fresh connection), by pid."""
    seen = {}
    for _ in range(tries):
        h = httpx.get(url + "/api/health", timeout=10).json()
        seen[h["pid"]] = h
        if len(seen) == processes:
            break
    return seen


def stream(ws, seq, view):
    """The tileset and tile frames of one camera update."""
    pos, d, far, *viewport = view
    ws.send(P.make_camera(seq, CameraView(pos, d, 60.0, viewport[0] if viewport else (640, 480), far)))
    tileset, tiles = None, []
    deadline = time.time() + 120
    while time.time() < deadline:
        msg = P.unpack(ws.recv(timeout=120))
        if msg["type"] == "tileset":
            tileset = msg
        elif msg["type"] == "tile":
            tiles.append(msg)
        assert msg["type"] != "error", msg
        if tileset and {tuple(t[:4]) for t in tileset["tiles"]} <= {(*m["key"], m["kind"]) for m in tiles}:
            return tileset, tiles
    raise AssertionError("timed out waiting for tiles")


def test_two_processes_serve_rest_and_websockets_and_go_with_their_parent(start):
    s = start("--processes", "2")
    procs = healths(s.url, 2)
    assert len(procs) == 2, f"REST answered by {len(procs)} process(es) only"
    assert all(h["processes"] == 2 for h in procs.values()) and {h["process"] for h in procs.values()} == {0, 1}
    assert set(procs) <= set(descendants(s.pid))

    with ExitStack() as open_sockets:
        sockets = []
        for _ in range(12):  # sessions land on both processes; each streams
            ws = open_sockets.enter_context(connect(s.ws_url, max_size=None))
            sockets.append(ws)
            ws.send(P.make_hello("mixed-300"))
            assert P.unpack(ws.recv(timeout=30))["type"] == "welcome"
            _, tiles = stream(ws, 1, NEAR_VIEW)
            assert tiles and all(m["kind"] == "instances" and m["data"] for m in tiles)
        by_pid = {pid: h["connections"] for pid, h in healths(s.url, 2).items()}
        assert sum(by_pid.values()) == 12 and min(by_pid.values()) > 0, by_pid

        # Far tiles from the shared frame bodies: the same fields and payload bytes REST serves
        _, tiles = stream(sockets[0], 2, FAR_VIEW)
        far = [m for m in tiles if m["kind"] == "far"]
        assert far
        for m in far[:4]:
            assert set(m) == {"type", "seq", "key", "kind", "lod", "distance", "asset", "data"} and m["seq"] == 2
            r = httpx.get(s.url + "/api/worlds/mixed-300/tiles/{}/{}/{}/far".format(*m["key"]), timeout=60)
            assert r.status_code == 200 and r.headers["etag"] == f'"{m["asset"]}"' and r.content == m["data"]
        assert sum(h["bakes"] for h in healths(s.url, 2).values()) > 0

    family = descendants(s.pid)  # the server processes, their bake workers, resource trackers
    assert any(alive(p) for p in family)
    assert not kill_and_outlived(s, family, 15), "processes outlived the killed parent"


def test_bad_process_count_is_a_one_line_error(tmp_path):
    r = subprocess.run([sys.executable, "-m", "server.cli", "serve", "--processes", "0", "--cache", str(tmp_path)],
                       capture_output=True, text=True, timeout=60, check=False)
    assert r.returncode == 2 and r.stderr.strip() == "cloudforest-server: error: --processes 0 must be at least 1"
