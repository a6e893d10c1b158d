"""Where a session selects a camera update's tiles (on the event loop when the last selection was
small and the optics are the same, else in a thread), and that every update gets its own tileset."""
import asyncio
import tempfile
import threading

from server import stream
from server.bakery import Bakery
from server.cache import AssetCache
from server.forest import Forest
from server.stream import Session
from shared.wire import protocol as P
from shared.wire.messages import CameraView, TileRef
from shared.world.spec import load_world
from shared.world.tiles import LodConfig, select_tiles

WORLD = load_world("mixed-300")
# every tile of mixed-300 up to level 5, held: the session sends tilesets and no tiles (nothing bakes)
EVERYTHING = [TileRef(lv, x, z, kind) for lv in range(6) for x in range(-4, 4) for z in range(-4, 4)
              for kind in ("instances", "far", "horizon")]


class LoopbackSocket:
    """The server's side of a websocket: frames the test puts in, frames the session sent."""

    def __init__(self):
        self.inbox: asyncio.Queue = asyncio.Queue()
        self.sent: list[dict] = []
        self.arrived = asyncio.Event()

    def put(self, frame: bytes) -> None:
        self.inbox.put_nowait({"type": "websocket.receive", "bytes": frame})

    async def accept(self):
        pass

    async def send_bytes(self, data):
        self.sent.append(P.unpack(data))
        self.arrived.set()

    async def receive(self):
        return await self.inbox.get()

    async def close(self, code=1000):
        pass


def view(x, far=600.0, viewport=(1024, 768)):
    return CameraView((x, 2.0, -100.0), (0.2, -0.1, 1.0), 60.0, viewport, far)


def run_session(cameras, monkeypatch):
    """Send ``cameras`` one at a time, each once the last one's tileset is back: the tilesets, and
    per camera whether its selection ran on the event loop's thread."""
    on_loop, real = [], stream.select_tiles

    def spy(*args):
        on_loop.append(threading.get_ident() == loop_thread)
        return real(*args)

    monkeypatch.setattr(stream, "select_tiles", spy)

    async def main():
        nonlocal loop_thread
        loop_thread = threading.get_ident()
        ws = LoopbackSocket()
        session = Session(ws, Forest(WORLD, AssetCache(tempfile.mkdtemp()), Bakery(1)), {})
        task = asyncio.create_task(session.run())
        ws.put(P.make_hello(WORLD.name, EVERYTHING))
        tilesets = []
        for seq, cam in enumerate(cameras, 1):
            ws.put(P.make_camera(seq, cam))
            while not any(f["type"] == "tileset" and f["seq"] == seq for f in ws.sent):
                ws.arrived.clear()
                await asyncio.wait_for(ws.arrived.wait(), 10)
            tilesets.append(next(f for f in ws.sent if f["type"] == "tileset" and f["seq"] == seq))
        ws.inbox.put_nowait({"type": "websocket.disconnect", "code": 1000})
        await asyncio.wait_for(task, 10)
        assert not [f for f in ws.sent if f["type"] in ("tile", "error")]
        return tilesets

    loop_thread = None
    return asyncio.run(main()), on_loop


def test_small_selections_run_on_the_loop_and_each_camera_gets_its_tileset(monkeypatch):
    cameras = [view(0.0), view(1.0), view(2.0), view(3.0),
               view(4.0, far=300.0),  # new far plane: its cost is unknown, a thread
               view(5.0, far=300.0),
               view(6.0, far=300.0, viewport=(2048, 1536)),  # new viewport: a thread
               view(7.0, far=300.0, viewport=(2048, 1536))]
    tilesets, on_loop = run_session(cameras, monkeypatch)
    # the first selection has no previous one to size it by: a thread
    assert on_loop == [False, True, True, True, False, True, False, True]
    prev = None
    for cam, ts in zip(cameras, tilesets):  # each answer is the walk's selection for that very camera
        prev = select_tiles(cam, WORLD.tile_size, WORLD.extent, LodConfig(), prev)
        assert ts["tiles"] == [[k.level, k.x, k.z, kind, int(lod), round(d, 2)] for k, lod, kind, d in prev.streamed()]
        assert ts["tiles"]


def test_big_selections_go_to_a_thread(monkeypatch):
    monkeypatch.setattr(stream, "INLINE_TILES", 5)  # mixed-300 selects 20 to 40 tiles: all big here
    tilesets, on_loop = run_session([view(0.0), view(1.0), view(2.0)], monkeypatch)
    assert on_loop == [False, False, False] and [len(t["tiles"]) > 5 for t in tilesets] == [True] * 3
