"""The server's bake cache: a :class:`shared.wire.blobstore.BlobStore` whose misses
are baked, once, however many requests wait for the same asset (single-flight).

Each bake is a task of the cache's own, not of the request that started it:
waiters await it shielded, so a waiter that is cancelled (a websocket camera
that moved, a client that hung up) leaves the bake to the others. The bake is
abandoned only when no waiter remains, and its result is stored whoever asked.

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


class Busy(RuntimeError):
    """Too many bakes are pending; asking again later may succeed (a 503 ``busy``)."""


class _Flight:
    """One bake in flight: its task and how many requests await it."""

    __slots__ = ("task", "waiters")

    def __init__(self, task: asyncio.Task):
        self.task, self.waiters = task, 0


class AssetCache(BlobStore):
    """The disk store of baked assets by content id, bounded to ``max_bytes``, that bakes its misses once.

    At most ``max_pending`` bakes are in flight at once; a miss beyond that raises :class:`Busy`."""

    def __init__(self, root: str | Path | None = None, max_bytes: int = 2 << 30, max_pending: int = 64):
        super().__init__(root, max_bytes)
        self.bakes = 0  # bakes this process ran through get_or_bake, for tests and stats
        self.max_pending = max_pending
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
        try:
            return await asyncio.shield(flight.task)
        finally:
            flight.waiters -= 1
            if flight.waiters == 0 and not flight.task.done():
                # Nobody wants it any more: stop it, and let a later request start afresh.
                self._inflight.pop(asset_id, None)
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
