"""The websocket side of the client, on its own thread with its own event loop.

The render thread calls :meth:`StreamClient.set_camera` as often as it likes
(latest wins) and drains :meth:`poll`; this thread keeps a connection, says
hello with the tiles the client already holds, forwards camera updates, and
on a dropped connection reconnects with exponential backoff and resumes from
the current camera.
"""
from __future__ import annotations

import asyncio
import logging
import queue
import threading

from websockets.asyncio.client import connect

from shared.wire import protocol as P
from shared.wire.messages import CameraView, TileRef

log = logging.getLogger("cloudforest.client")


class StreamClient:
    """A websocket stream to one server, run on a daemon thread.

    ``have`` is a callable returning the :class:`TileRef` s on hand; it is read
    at each (re)connect for the hello, so nothing the client holds is sent again.
    Received frames are decoded into dicts and queued for :meth:`poll`.
    """

    def __init__(self, ws_url: str, world: str | None = None, have=lambda: ()):
        self.ws_url = ws_url
        self.world = world
        self.have = have
        self.inbox: "queue.Queue[dict]" = queue.Queue()
        self.bytes_received = 0
        self.frames_received = 0
        self.connects = 0
        self.connected = threading.Event()
        self._camera = None
        self._seq = 0
        self._wake = None
        self._loop = None
        self._stop = False
        self._outbox: list[bytes] = []
        self._thread = threading.Thread(target=self._run, name="cloudforest-stream", daemon=True)

    # ---- render-thread API ---------------------------------------------------------------
    def start(self) -> "StreamClient":
        """Start the stream thread; returns self."""
        self._thread.start()
        return self

    def set_camera(self, view: CameraView) -> int:
        """Queue ``view`` for the server (latest wins); returns its sequence number."""
        self._seq += 1
        self._camera = (self._seq, view)
        self._notify()
        return self._seq

    def release(self, refs) -> None:
        """Tell the server these :class:`TileRef` s were evicted (it may send them again)."""
        tiles = sorted({TileRef(*r) for r in refs})
        if tiles:
            self._outbox.append(P.make_tiles("release", tiles))
            self._notify()

    def poll(self, limit: int = 10_000) -> list[dict]:
        """Up to ``limit`` received frames, oldest first, without waiting."""
        out = []
        while len(out) < limit:
            try:
                out.append(self.inbox.get_nowait())
            except queue.Empty:
                break
        return out

    def stop(self) -> None:
        """Close the connection and join the thread."""
        self._stop = True
        self._notify()
        self._thread.join(timeout=5)

    def _notify(self):
        if self._loop is not None and self._wake is not None:
            self._loop.call_soon_threadsafe(self._wake.set)

    # ---- stream thread --------------------------------------------------------------------
    def _run(self):
        asyncio.run(self._main())

    async def _main(self):
        self._loop = asyncio.get_running_loop()
        self._wake = asyncio.Event()
        backoff = 0.25
        failures = 0   # attempts in a row that did not get as far as a session
        warned = False
        while not self._stop:
            in_session = False
            try:
                async with connect(self.ws_url, max_size=None, open_timeout=10, ping_interval=20) as ws:
                    self.connects += 1
                    await ws.send(P.make_hello(self.world, have=list(self.have())))
                    backoff, failures, in_session = 0.25, 0, True
                    self.connected.set()
                    if warned:
                        log.warning("stream to %s connected again", self.ws_url)
                        warned = False
                    await self._session(ws)
            except Exception as err:
                if self._stop:
                    break
                failures += 0 if in_session else 1
                # A dropped session, or attempts failing again and again, is a warning, so a viewer
                # with no logging set up still says why it stalls; one failed first try is not.
                level = logging.WARNING if in_session or failures >= 2 else logging.INFO
                warned |= level == logging.WARNING
                log.log(level, "stream to %s %s (%s: %s); retrying in %.1f s", self.ws_url,
                        "lost" if in_session else f"failed, attempt {failures}", type(err).__name__, err, backoff)
                self.inbox.put({"type": "disconnected", "reason": str(err)})
            self.connected.clear()
            if self._stop:
                break
            await asyncio.sleep(backoff)
            backoff = min(backoff * 2, 5.0)

    async def _session(self, ws):
        async def receiver():
            async for frame in ws:
                self.bytes_received += len(frame)
                self.frames_received += 1
                self.inbox.put(P.unpack(frame))

        recv = asyncio.create_task(receiver())
        sent_seq = None
        try:
            while not self._stop and not recv.done():
                # Cleared before the sends: a camera set while one is being sent wakes the next turn.
                self._wake.clear()
                cam = self._camera
                if cam is not None and cam[0] != sent_seq:
                    sent_seq = cam[0]
                    await ws.send(P.make_camera(*cam))
                while self._outbox:
                    await ws.send(self._outbox.pop(0))
                try:
                    await asyncio.wait_for(self._wake.wait(), timeout=0.5)
                except asyncio.TimeoutError:
                    pass
            if recv.done() and recv.exception():
                raise recv.exception()
        finally:
            recv.cancel()
            try:
                await recv
            except (asyncio.CancelledError, Exception):
                pass  # the reason, if any, was raised above
