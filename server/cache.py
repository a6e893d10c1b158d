"""The server's bake cache: a :class:`shared.wire.blobstore.BlobStore` whose misses
are baked, once, however many requests wait for the same asset (single-flight).
"""
from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Awaitable, Callable

from shared.wire.blobstore import BlobStore, InvalidId, check_id

InvalidAssetId = InvalidId
__all__ = ["AssetCache", "InvalidAssetId", "check_id"]


class AssetCache(BlobStore):
    """The disk store of baked assets by content id, bounded to ``max_bytes``, that bakes its misses once."""

    def __init__(self, root: str | Path | None = None, max_bytes: int = 2 << 30):
        super().__init__(root, max_bytes)
        self.bakes = 0  # bakes run through get_or_bake, for tests and stats
        self._inflight: dict[str, asyncio.Future] = {}

    async def get_or_bake(self, asset_id: str, bake: Callable[[], Awaitable[bytes]]) -> bytes:
        """Cached payload, or the result of exactly one ``bake()`` shared by all waiters."""
        data = await asyncio.to_thread(self.get, asset_id)
        if data is not None:
            return data
        pending = self._inflight.get(asset_id)
        if pending is not None:
            return await asyncio.shield(pending)
        fut = asyncio.get_running_loop().create_future()
        self._inflight[asset_id] = fut
        try:
            self.bakes += 1
            data = await bake()
            await asyncio.to_thread(self.put, asset_id, data)
            fut.set_result(data)
            return data
        except BaseException as err:
            fut.set_exception(err)
            fut.exception()  # mark retrieved: waiters re-raise it, nobody else must
            raise
        finally:
            self._inflight.pop(asset_id, None)
