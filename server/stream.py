"""One websocket client: hello, then camera updates; tiles streamed nearest first.

Per connection: the set of tiles the client holds, a bounded send queue (a
slow client blocks its own producer, never grows the server's memory), and a
producer task that a newer camera update cancels, so stale tiles are never
sent. Bad frames get an error frame; the connection and everyone else carry on.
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
from .forest import Forest, NotFound

log = logging.getLogger("cloudforest.stream")

SEND_QUEUE = 16           # frames waiting for a slow client, at most
HELLO_TIMEOUT = 10.0
MAX_ERRORS = 100          # a client that sends only garbage is dropped after this many


class Session:
    """One client connection: validates its frames and streams the tiles its camera needs."""

    def __init__(self, ws: WebSocket, forest: Forest, stats: dict):
        self.ws = ws
        self.forest = forest
        self.stats = stats
        self.queue: asyncio.Queue[bytes] = asyncio.Queue(SEND_QUEUE)
        self.have: set[TileRef] = set()
        self.world = None
        self.selection = None
        self.producer: asyncio.Task | None = None
        self.errors = 0

    async def error(self, code: str, message: str) -> None:
        """Queue an error frame (dropped when the client is not reading)."""
        self.errors += 1
        self.stats["errors"] = self.stats.get("errors", 0) + 1
        try:
            self.queue.put_nowait(P.make_error(code, message))
        except asyncio.QueueFull:
            pass  # the client is not reading; it will see the close instead

    async def sender(self) -> None:
        """Send queued frames in order, forever (cancelled when the session ends)."""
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
                await self.ws.send_bytes(P.make_error(err.code, str(err)))
            await self.close(P.CLOSE_BAD_HELLO)
            return
        if hello["type"] != "hello":
            await self.ws.send_bytes(P.make_error("expected_hello", "the first frame must be a hello"))
            await self.close(P.CLOSE_BAD_HELLO)
            return
        try:
            self.world = self.forest.world(hello["world"])
        except NotFound as err:
            await self.ws.send_bytes(P.make_error("unknown_world", str(err)))
            await self.close(P.CLOSE_UNKNOWN_WORLD)
            return
        self.have = set(hello["have"])
        species = self.forest.species(self.world)
        await self.ws.send_bytes(P.pack({
            "type": "welcome", "version": P.PROTOCOL_VERSION, "world_id": self.world.id,
            "world": self.world.to_dict(), "species": [s.__dict__ for s in species],
            "far_layers": [s.coarse for s in species], "lod": self.forest.lod.to_dict()}))
        sender = asyncio.create_task(self.sender())
        try:
            while True:
                try:
                    msg = await self.receive()
                except P.ProtocolError as err:
                    if err.code == "too_big":
                        await self.close(P.CLOSE_TOO_BIG)
                        return
                    await self.error(err.code, str(err))
                    if self.errors > MAX_ERRORS:
                        await self.close(P.CLOSE_PROTOCOL_ERROR)
                        return
                    continue
                await self.handle(msg)
        except WebSocketDisconnect:
            pass
        finally:
            for task in (self.producer, sender):
                if task is not None:
                    task.cancel()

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
            self.producer = asyncio.create_task(self.produce(msg))
        elif kind == "have":
            self.have.update(msg["tiles"])
        elif kind == "release":
            self.have.difference_update(msg["tiles"])
        elif kind == "ping":
            await self.queue.put(P.pack({"type": "pong", "time": time.time()}))
        elif kind == "hello":
            await self.error("unexpected_hello", "hello was already received")

    async def produce(self, cam: dict) -> None:
        """Send the tile set of one camera, then its tiles nearest first (cancelled by the next camera)."""
        try:
            sel = await asyncio.to_thread(select_tiles, cam["camera"], self.world.tile_size, self.world.extent,
                                          config=self.forest.lod, previous=self.selection)
        except ValueError as err:
            await self.error("bad_camera", str(err))
            return
        self.selection = sel
        streamed = sel.streamed()
        await self.queue.put(P.pack({"type": "tileset", "seq": cam["seq"], "tiles": [
            [k.level, k.x, k.z, kind, int(lod), round(float(d), 2)] for k, lod, kind, d in streamed]}))
        for key, lod, kind, dist in streamed:  # nearest first
            tag = TileRef(key.level, key.x, key.z, kind)
            if tag in self.have:
                continue
            try:
                if kind == "instances":
                    data = await self.forest.instances(self.world, key)
                    asset = None
                else:
                    asset = self.forest.tile_asset_id(self.world, key, kind)
                    data = await self.forest.asset(asset)
            except (BakeError, NotFound) as err:
                await self.error("bake_failed", f"tile {key.level}/{key.x}/{key.z} {kind}: {err}")
                continue
            await self.queue.put(P.pack({"type": "tile", "seq": cam["seq"], "key": list(key), "kind": kind,
                                         "lod": int(lod), "distance": round(float(dist), 2), "asset": asset,
                                         "data": data}))
            self.have.add(tag)
            self.stats["tiles_sent"] = self.stats.get("tiles_sent", 0) + 1

    async def close(self, code: int) -> None:
        """Close the socket with ``code``, ignoring a peer that is already gone."""
        try:
            await self.ws.close(code)
        except Exception:
            pass
