"""Websocket streaming against a real server: order, completeness, cancellation, fuzzing."""
import random
import time

import msgpack
import pytest
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from shared.wire import protocol as P
from shared.wire.messages import CameraView, TileRef

# Within 140 m only near and middle (instance) tiles are selected: no bakes needed.
NEAR_FAR = 70.0  # within the middle ring (75 m): instance tiles only


def hello(ws, world="mixed-300", have=()):
    ws.send(P.make_hello(world, have))
    msg = P.unpack(ws.recv(timeout=30))
    assert msg["type"] == "welcome", msg
    return msg


def camera(ws, seq, pos, direction=(0.0, -0.2, 1.0), far=NEAR_FAR):
    ws.send(P.make_camera(seq, CameraView(pos, direction, 60.0, (640, 480), far)))


def collect(ws, seq, timeout=60, have=frozenset()):
    """Frames until every tile of the tileset for ``seq`` is on hand (received now or in ``have``)."""
    tileset, tiles, others = None, [], []
    deadline = time.time() + timeout
    while time.time() < deadline:
        msg = P.unpack(ws.recv(timeout=timeout))
        if msg["type"] == "tileset" and msg["seq"] == seq:
            tileset = msg
        elif msg["type"] == "tile":
            tiles.append(msg)
        else:
            others.append(msg)
        if tileset is not None:
            wanted = {(t[0], t[1], t[2], t[3]) for t in tileset["tiles"]}
            got = {(*m["key"], m["kind"]) for m in tiles if m["seq"] == seq}
            if wanted <= got | have:
                return tileset, tiles, others
    raise AssertionError("timed out waiting for tiles")


def test_stream_is_complete_nearest_first_without_duplicates(server):
    with connect(server.ws_url, max_size=None) as ws:
        welcome = hello(ws)
        assert welcome["version"] == P.PROTOCOL_VERSION and len(welcome["species"]) == 5
        camera(ws, 1, (0.0, 2.0, 0.0))
        tileset, tiles, _ = collect(ws, 1)
        assert len(tileset["tiles"]) >= 4
        keys = [(*m["key"], m["kind"]) for m in tiles]
        assert len(keys) == len(set(keys)), "duplicate tiles"
        d = [m["distance"] for m in tiles]
        assert d == sorted(d), "not nearest first"
        # plants, and slices only of the base tiles that also came as plants (the slice band's)
        plants = {tuple(m["key"]) for m in tiles if m["kind"] == "instances"}
        assert plants and all(m["data"] for m in tiles)
        assert all(m["kind"] == "instances" or (m["kind"] == "horizon" and tuple(m["key"]) in plants) for m in tiles)
        # the same view again: the client has everything, nothing is resent
        camera(ws, 2, (0.0, 2.0, 0.5))
        tileset2, tiles2, _ = collect(ws, 2, have=set(keys))
        sent_again = {(*m["key"], m["kind"]) for m in tiles2} & set(keys)
        assert not sent_again


def test_reconnect_with_have_list_gets_none_of_it_again(server):
    """The hello's ``have`` (typed [level, x, z, kind] refs) is honoured: nothing listed is resent."""
    with connect(server.ws_url, max_size=None) as ws:
        hello(ws)
        camera(ws, 1, (30.0, 2.0, 30.0))
        _, tiles, _ = collect(ws, 1)
    held = [TileRef(*m["key"], m["kind"]) for m in tiles]
    assert held
    with connect(server.ws_url, max_size=None) as ws:
        welcome = hello(ws, have=held)
        assert welcome["lod"]["plant_near"] > 0  # the client's rings come from the server
        camera(ws, 1, (30.0, 2.0, 30.0))
        _, again, _ = collect(ws, 1, have=set(map(tuple, held)))
        resent = {(*m["key"], m["kind"]) for m in again} & set(map(tuple, held))
        assert not resent, f"{len(resent)} of {len(held)} listed tiles were sent again"


def test_moved_camera_cancels_stale_tiles(server):
    with connect(server.ws_url, max_size=None) as ws:
        hello(ws)
        camera(ws, 1, (-120.0, 2.0, -120.0), far=400.0)  # many tiles; we do not read yet
        camera(ws, 2, (120.0, 2.0, 120.0))
        tileset_b = None
        stale_after_b = 0
        a_tiles = 0
        deadline = time.time() + 90
        while time.time() < deadline:
            msg = P.unpack(ws.recv(timeout=60))
            if msg["type"] == "tileset" and msg["seq"] == 2:
                tileset_b = msg
                wanted = {(t[0], t[1], t[2], t[3]) for t in msg["tiles"]}
                got = set()
            elif msg["type"] == "tile":
                if msg["seq"] == 1:
                    a_tiles += 1
                    if tileset_b is not None:
                        stale_after_b += 1
                elif tileset_b is not None:
                    got.add((*msg["key"], msg["kind"]))
                    if wanted <= got:
                        break
        assert tileset_b is not None and wanted <= got
        assert stale_after_b <= P.MAX_TILES_PER_MESSAGE and stale_after_b <= 16 + 1, \
            "tiles of the old view kept coming after the new tileset"
        assert a_tiles < 60, f"{a_tiles} tiles of the cancelled view were sent"


def test_bad_hello_and_unknown_world_close_with_codes(server):
    with connect(server.ws_url) as ws:
        ws.send(P.pack({"type": "camera"}))
        err = P.unpack(ws.recv(timeout=10))
        assert err["type"] == "error"
        with pytest.raises(Exception):
            ws.recv(timeout=10)
        assert ws.close_code == P.CLOSE_BAD_HELLO
    with connect(server.ws_url) as ws:
        ws.send(P.make_hello("atlantis"))
        assert P.unpack(ws.recv(timeout=10))["code"] == "unknown_world"
        with pytest.raises(Exception):
            ws.recv(timeout=10)
        assert ws.close_code == P.CLOSE_UNKNOWN_WORLD


def test_oversize_frame_closes_1009(server):
    with connect(server.ws_url, max_size=None) as ws:
        hello(ws)
        ws.send(b"\x80" + b"x" * (P.MAX_CLIENT_FRAME + 10))
        with pytest.raises(Exception):
            while True:
                ws.recv(timeout=10)
        assert ws.close_code == P.CLOSE_TOO_BIG


def mutations(rng):
    good = [P.make_camera(1, CameraView((0, 2, 0), (0, 0, 1), 60, (64, 64), NEAR_FAR)), P.make_hello("mixed-300"),
            P.pack({"type": "have", "tiles": [[0, 1, 2]]}), P.pack({"type": "ping"})]
    values = [None, True, -1, 2**64 - 1, -2**63, 1e308, float("nan"), float("inf"), "x" * 50, b"\x00" * 10, [], {}, [[1]],
              [1, 2, 3], {"a": 1}]
    for i in range(3000):
        r = rng.random()
        if r < 0.3:
            b = bytearray(rng.choice(good))
            for _ in range(rng.randint(1, 5)):
                b[rng.randrange(len(b))] = rng.randrange(256)
            yield bytes(b)
        elif r < 0.6:
            msg = msgpack.unpackb(rng.choice(good))
            key = rng.choice(list(msg) + ["type", "position", "viewport", "fov", "tiles", "zzz"])
            msg[key] = rng.choice(values)
            yield msgpack.packb(msg, use_bin_type=True)
        elif r < 0.8:
            yield bytes(rng.randrange(256) for _ in range(rng.randint(0, 64)))
        else:
            yield msgpack.packb(rng.choice(values + [{"type": rng.choice(values)}]), use_bin_type=True)


def test_fuzzed_frames_get_errors_and_the_server_keeps_serving(server):
    rng = random.Random(1234)
    frames = list(mutations(rng))
    sent, errors = 0, 0

    def drain(wait):
        """Read what has arrived; False once the server has closed the connection."""
        nonlocal errors
        try:
            while True:
                if P.unpack(ws.recv(timeout=wait)).get("type") == "error":
                    errors += 1
        except TimeoutError:
            return True
        except ConnectionClosed as err:
            # a client sending only garbage is dropped after 100 errors, with 1002
            assert err.rcvd is None or err.rcvd.code in (P.CLOSE_PROTOCOL_ERROR, P.CLOSE_TOO_BIG, 1000)
            return False

    with connect(server.ws_url, max_size=None) as ws:
        hello(ws)
        for i, frame in enumerate(frames):
            try:
                ws.send(frame)
                sent += 1
            except Exception:
                break  # the server may close a connection that sent only garbage
            if i % 50 == 0 and not drain(0.001):
                break
        try:
            drain(0.5)
        except Exception:
            pass
    # under load the server may drop a garbage-only client (1002) before all error frames are read
    assert sent >= 100 and errors >= 10, (sent, errors)
    # Whatever that client did, a well-behaved one is served normally.
    with connect(server.ws_url, max_size=None) as ws:
        hello(ws)
        camera(ws, 7, (10.0, 2.0, 10.0))
        tileset, tiles, _ = collect(ws, 7)
        assert tiles
    assert server.proc.poll() is None
