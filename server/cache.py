"""The server's bake cache: a :class:`shared.wire.blobstore.BlobStore` whose misses
are baked, once, however many requests wait for the same asset (single-flight).

Each bake is a task of the cache's own, not of the request that started it:
waiters await it shielded, so a waiter that is cancelled (a websocket camera
that moved, a client that hung up) leaves the bake to the others. The bake is
abandoned only when no waiter has remained for a short grace (a re-ask finds it still
going), and its result is stored whoever asked.

Several server processes may share one cache folder (``serve --processes N``):
a bake holds an exclusive ``flock`` on ``<id>.lock`` next to its file, so the
same asset is baked by one process while the others wait for its file.
"""
from __future__ import annotations

import asyncio
import fcntl
import logging
import os
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Awaitable, Callable

from shared.wire.blobstore import BlobStore, InvalidId, check_id

InvalidAssetId = InvalidId
__all__ = ["AssetCache", "Busy", "InvalidAssetId", "check_id"]

log = logging.getLogger("cloudforest.cache")

LOCK_POLL_S = 0.05  # how often a bake waiting on another process's lock looks again (bakes take 0.1-2 s)
# How long a bake that its last waiter left is kept for a new one. A websocket camera update
# cancels the session's producer and with it the one bake it awaited; the next producer, for a
# camera that barely moved or a client's re-ask (client/retry.py), asks for the same tile
# within milliseconds, and a bake cancelled at once was baked again from the start: a worker
# finishes a bake it has begun either way (server/bakery.py throws the result away). Past the
# grace the bake is stopped, so a queued one for a view left behind does not hold a worker.
ABANDON_GRACE_S = 1.5


class Busy(RuntimeError):
    """Too many bakes are pending; asking again later may succeed (a 503 ``busy``)."""


class _Flight:
    """One bake in flight: its task, how many requests await it, and since when none has."""

    __slots__ = ("task", "waiters", "idle_since")

    def __init__(self, task: asyncio.Task):
        self.task, self.waiters, self.idle_since = task, 0, None


class AssetCache(BlobStore):
    """The disk store of baked assets by content id, bounded to ``max_bytes``, that bakes its misses once.

    At most ``max_pending`` bakes are in flight at once; a miss beyond that raises :class:`Busy`.
    A bake no request awaits any more is stopped ``abandon_grace`` seconds later unless one
    comes back for it (:data:`ABANDON_GRACE_S`)."""

    def __init__(self, root: str | Path | None = None, max_bytes: int = 2 << 30, max_pending: int = 64,
                 abandon_grace: float = ABANDON_GRACE_S):
        super().__init__(root, max_bytes)
        if not abandon_grace >= 0:
            raise ValueError(f"abandon_grace {abandon_grace!r} must be >= 0 seconds")
        self.bakes = 0  # bakes this process ran through get_or_bake, for tests and stats
        self.max_pending = max_pending
        self.abandon_grace = float(abandon_grace)
        self._inflight: dict[str, _Flight] = {}

    @property
    def pending(self) -> int:
        """Bakes in flight now."""
        return len(self._inflight)

    async def get_or_bake(self, asset_id: str, bake: Callable[[], Awaitable[bytes]]) -> bytes:
        """Cached payload, or the result of exactly one ``bake()`` shared by all waiters."""
        data = await asyncio.to_thread(self.get, asset_id)
        if data is not None:
            return data
        flight = self._inflight.get(asset_id)
        if flight is None:
            if len(self._inflight) >= self.max_pending:
                raise Busy(f"{len(self._inflight)} bakes are pending (the limit); try again later")
            flight = self._inflight[asset_id] = _Flight(asyncio.create_task(self._bake(asset_id, bake)))
            flight.task.add_done_callback(lambda t, f=flight: self._landed(asset_id, f))
        flight.waiters += 1
        flight.idle_since = None
        try:
            return await asyncio.shield(flight.task)
        finally:
            flight.waiters -= 1
            if flight.waiters == 0 and not flight.task.done():
                loop = asyncio.get_running_loop()
                flight.idle_since = loop.time()
                if self.abandon_grace > 0:
                    loop.call_later(self.abandon_grace, self._abandon, asset_id, flight)
                else:
                    self._abandon(asset_id, flight)

    def _abandon(self, asset_id: str, flight: _Flight) -> None:
        """Stop ``flight`` if nobody has wanted it for the grace, and let a later request start afresh."""
        if flight.waiters or flight.task.done():
            return
        if asyncio.get_running_loop().time() - flight.idle_since < self.abandon_grace - 1e-3:
            return  # left again since: that leaving's own timer decides
        if self._inflight.get(asset_id) is flight:
            del self._inflight[asset_id]
        flight.task.cancel()

    async def _bake(self, asset_id: str, bake: Callable[[], Awaitable[bytes]]) -> bytes:
        async with self._locked(asset_id):
            data = await asyncio.to_thread(self.get, asset_id)  # another process may have baked it meanwhile
            if data is None:
                self.bakes += 1
                data = await bake()
                await asyncio.to_thread(self.put, asset_id, data)
        return data

    @asynccontextmanager
    async def _locked(self, asset_id: str):
        """Hold the cross-process bake lock of ``asset_id``, polling (so a cancelled bake
        stops waiting at once); the lock file is removed by the holder on release."""
        path = self.path(asset_id).with_name(asset_id + ".lock")
        path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                while True:
                    try:
                        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                        break
                    except BlockingIOError:
                        await asyncio.sleep(LOCK_POLL_S)
                try:  # the last holder removes the file: a lock on a removed file locks nothing
                    if os.stat(path).st_ino == os.fstat(fd).st_ino:
                        break
                except FileNotFoundError:
                    pass
            except BaseException:
                os.close(fd)
                raise
            os.close(fd)
        try:
            yield
        finally:
            path.unlink(missing_ok=True)
            os.close(fd)

    def _landed(self, asset_id: str, flight: _Flight) -> None:
        if self._inflight.get(asset_id) is flight:
            del self._inflight[asset_id]
        if not flight.task.cancelled():
            flight.task.exception()  # retrieved: its waiters re-raise it, nobody else must
