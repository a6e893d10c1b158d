"""One websocket client: hello, then camera updates; tiles streamed nearest first.

Per connection: the set of tiles the client holds (bounded), a bounded send
queue (a slow client blocks its own producer, never grows the server's memory),
and a producer task that a newer camera update cancels, so stale tiles are never
sent. Bad frames get an error frame; the connection and everyone else carry on.

Every task of a session is supervised: the receiver, the sender and the
producer run side by side, and the end or failure of any of them (a client
gone, a send that fails, an idle timeout, a bug) ends the session, cancels and
awaits the others and frees its state. Nothing the receiver does waits on the
send queue, so a client that stops reading cannot wedge its own session.
"""
from __future__ import annotations

import asyncio
import logging
import time

from starlette.websockets import WebSocket, WebSocketDisconnect

from shared.wire import protocol as P
from shared.wire.messages import TileRef
from shared.world.tiles import select_tiles

from .bakery import BakeError
from .cache import Busy
from .forest import Forest, NotFound
from .limits import Limits

log = logging.getLogger("cloudforest.stream")

SEND_QUEUE = 16           # frames waiting for a slow client, at most
HELLO_TIMEOUT = 10.0
MAX_ERRORS = 100          # a client that sends only garbage is dropped after this many
# A camera update whose last selection had at most this many tiles, with the same fov, viewport
# and far plane, is selected on the event loop: 0.2 ms for mixed-300's 23 tiles, under 1 ms for 257
# (bench/bench_tiles.py), against 0.1 ms for a thread hop, whose GIL handoffs hold up the loop's
# sends besides. Bigger selections (a huge viewport or far plane) go to a thread.
INLINE_TILES = 300


class Session:
    """One client connection: validates its frames and streams the tiles its camera needs."""

    def __init__(self, ws: WebSocket, forest: Forest, stats: dict, limits: Limits = Limits()):
        self.ws = ws
        self.forest = forest
        self.stats = stats
        self.limits = limits
        self.queue: asyncio.Queue[bytes] = asyncio.Queue(SEND_QUEUE)
        self.have: set[TileRef] = set()
        self.world = None
        self.selection = None
        self.optics = None  # (fov_y, viewport, far) of the camera self.selection was made for
        self.producer: asyncio.Task | None = None
        self.errors = 0
        self.failed: asyncio.Future | None = None  # set by supervise(): a close code ends the session

    async def error(self, code: str, message: str) -> None:
        """Queue an error frame (dropped when the client is not reading)."""
        self.errors += 1
        self.stats["errors"] = self.stats.get("errors", 0) + 1
        self.offer(P.make_error(code, message))

    def offer(self, frame: bytes) -> None:
        """Queue a frame the client may miss (an error, a pong): dropped when it is not reading."""
        try:
            self.queue.put_nowait(frame)
        except asyncio.QueueFull:
            pass  # the client is not reading; it will see the close instead

    async def sender(self) -> None:
        """Send queued frames in order until a send fails (the client has gone)."""
        while True:
            frame = await self.queue.get()
            await self.ws.send_bytes(frame)
            self.stats["frames_sent"] = self.stats.get("frames_sent", 0) + 1
            self.stats["bytes_sent"] = self.stats.get("bytes_sent", 0) + len(frame)

    async def run(self) -> None:
        """The whole session: hello, welcome, then frames until the client goes."""
        await self.ws.accept()
        try:
            hello = await asyncio.wait_for(self.receive(), HELLO_TIMEOUT)
        except (asyncio.TimeoutError, P.ProtocolError, WebSocketDisconnect) as err:
            if isinstance(err, P.ProtocolError):
                await self.send_now(P.make_error(err.code, str(err)))
            await self.close(P.CLOSE_BAD_HELLO)
            return
        if hello["type"] != "hello":
            await self.send_now(P.make_error("expected_hello", "the first frame must be a hello"))
            await self.close(P.CLOSE_BAD_HELLO)
            return
        try:
            self.world = self.forest.world(hello["world"])
        except NotFound as err:
            await self.send_now(P.make_error("unknown_world", str(err)))
            await self.close(P.CLOSE_UNKNOWN_WORLD)
            return
        self.hold(hello["have"])
        species = self.forest.species(self.world)
        if not await self.send_now(P.pack({
                "type": "welcome", "version": P.PROTOCOL_VERSION, "world_id": self.world.id,
                "world": self.world.to_dict(), "species": [s.__dict__ for s in species],
                "far_layers": [s.coarse for s in species], "lod": self.forest.lod.to_dict()})):
            return
        await self.supervise()

    async def supervise(self) -> None:
        """Run the receiver and the sender until either ends; then end everything."""
        self.failed = asyncio.get_running_loop().create_future()
        tasks = [asyncio.create_task(self.receiver(), name="ws-receiver"),
                 asyncio.create_task(self.sender(), name="ws-sender")]
        try:
            done, _ = await asyncio.wait([*tasks, self.failed], return_when=asyncio.FIRST_COMPLETED)
            for t in done:
                if t is not self.failed and not t.cancelled() and t.exception() is not None \
                        and not isinstance(t.exception(), (WebSocketDisconnect, OSError, RuntimeError)):
                    log.error("session task %s failed", t.get_name(), exc_info=t.exception())
            code = self.failed.result() if self.failed.done() and not self.failed.cancelled() else None
        finally:
            if self.producer is not None:
                tasks.append(self.producer)
            for t in tasks:
                t.cancel()
            await asyncio.gather(*tasks, return_exceptions=True)
            if not self.failed.done():
                self.failed.cancel()
            self.have.clear()
            self.selection = None
        await self.close(code or 1000)

    def end(self, code: int) -> None:
        """End the session with close ``code`` (from any of its tasks)."""
        if not self.failed.done():
            self.failed.set_result(code)

    async def receiver(self) -> None:
        """Validate and act on client frames until the client goes or idles too long."""
        while True:
            try:
                msg = await asyncio.wait_for(self.receive(), self.limits.idle_timeout)
            except asyncio.TimeoutError:
                self.offer(P.make_error("idle", f"no frame for {self.limits.idle_timeout:g} s"))
                self.end(P.CLOSE_IDLE)
                return
            except WebSocketDisconnect:
                return
            except P.ProtocolError as err:
                if err.code == "too_big":
                    self.end(P.CLOSE_TOO_BIG)
                    return
                await self.error(err.code, str(err))
                if self.errors > MAX_ERRORS:
                    self.end(P.CLOSE_PROTOCOL_ERROR)
                    return
                continue
            await self.handle(msg)

    def hold(self, tiles) -> None:
        """Record ``tiles`` as held by the client, up to MAX_HAVE; an error frame past that."""
        room = P.MAX_HAVE - len(self.have)
        tiles = [t for t in tiles if t not in self.have]
        if len(tiles) > room:
            self.offer(P.make_error("have_full", f"the server tracks at most {P.MAX_HAVE} held tiles per "
                                                 f"connection; {len(tiles) - room} not recorded (send release)"))
            tiles = tiles[:max(room, 0)]
        self.have.update(tiles)

    async def send_now(self, frame: bytes) -> bool:
        """Send one frame before the sender runs; False when the client has gone."""
        try:
            await self.ws.send_bytes(frame)
            return True
        except Exception:
            return False

    async def receive(self) -> dict:
        """The next client frame, validated (ProtocolError) and normalised."""
        message = await self.ws.receive()
        if message["type"] == "websocket.disconnect":
            raise WebSocketDisconnect(message.get("code", 1000))
        data = message.get("bytes")
        if data is None:
            raise P.ProtocolError("not_binary", "frames must be binary msgpack")
        return P.parse_client(data)

    async def handle(self, msg: dict) -> None:
        """Act on one validated frame."""
        kind = msg["type"]
        if kind == "camera":
            if self.producer is not None:
                self.producer.cancel()  # stale tiles of the old view are not sent
            self.producer = asyncio.create_task(self.produce(msg), name="ws-producer")
            self.producer.add_done_callback(self._produced)
        elif kind == "have":
            self.hold(msg["tiles"])
        elif kind == "release":
            self.have.difference_update(msg["tiles"])
        elif kind == "ping":
            self.offer(P.pack({"type": "pong", "time": time.time()}))
        elif kind == "hello":
            await self.error("unexpected_hello", "hello was already received")

    def _produced(self, task: asyncio.Task) -> None:
        if not task.cancelled() and task.exception() is not None:
            log.error("tile producer failed", exc_info=task.exception())
            self.end(P.CLOSE_INTERNAL)

    async def produce(self, cam: dict) -> None:
        """Send the tile set of one camera, then its tiles nearest first (cancelled by the next camera)."""
        view, prev = cam["camera"], self.selection
        optics = (view.fov_y, view.viewport, view.far)
        args = (view, self.world.tile_size, self.world.extent, self.forest.lod, prev)
        try:
            if prev is not None and optics == self.optics and len(prev.tiles) <= INLINE_TILES:
                sel = select_tiles(*args)
            else:
                sel = await asyncio.to_thread(select_tiles, *args)
        except ValueError as err:
            await self.error("bad_camera", str(err))
            return
        self.selection, self.optics = sel, optics
        streamed = [t for t in sel.streamed() if t[0].level <= P.MAX_BAKE_LEVEL]
        dropped = len(sel.tiles) - len({t[0] for t in streamed})
        if dropped:  # only an extreme viewport or fov selects such coarse tiles
            await self.error("level_too_high", f"{dropped} tiles above level "
                                               f"{P.MAX_BAKE_LEVEL} left out of the tileset")
        await self.queue.put(P.pack({"type": "tileset", "seq": cam["seq"], "tiles": [
            [k.level, k.x, k.z, kind, int(lod), round(float(d), 2)] for k, lod, kind, d in streamed]}))
        for key, lod, kind, dist in streamed:  # nearest first
            tag = TileRef(key.level, key.x, key.z, kind)
            if tag in self.have:
                continue
            try:
                if kind == "instances":
                    body = await self.forest.instance_body(self.world, key)
                else:
                    body = await self.forest.tile_body(self.forest.tile_asset_id(self.world, key, kind))
            except Busy as err:
                await self.error("busy", f"tile {key.level}/{key.x}/{key.z} {kind}: {err}")
                continue
            except (BakeError, NotFound) as err:
                await self.error("bake_failed", f"tile {key.level}/{key.x}/{key.z} {kind}: {err}")
                continue
            # Only the head (seq, key, kind, lod, distance) is encoded per send: the body holding the
            # payload was encoded once for every client (packing the whole dict per send took 1.4-2x
            # as long for 0.4-4 MB tiles).
            await self.queue.put(P.make_tile(cam["seq"], key, kind, lod, dist, body))
            self.have.add(tag)
            self.stats["tiles_sent"] = self.stats.get("tiles_sent", 0) + 1

    async def close(self, code: int) -> None:
        """Close the socket with ``code``, ignoring a peer that is already gone."""
        try:
            await self.ws.close(code)
        except Exception:
            pass
