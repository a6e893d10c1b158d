import asyncio
import os
import time

import pytest

from server.cache import AssetCache, InvalidAssetId

AID = "0123456789abcdef0123456789abcdef"


def test_put_get_round_trip_and_atomic_files(tmp_path):
    c = AssetCache(tmp_path)
    c.put(AID, b"payload" * 100)
    assert c.get(AID) == b"payload" * 100
    assert not list(tmp_path.rglob("*.tmp"))


def test_truncated_or_flipped_file_is_not_served(tmp_path):
    c = AssetCache(tmp_path)
    c.put(AID, b"x" * 1000)
    p = c.path(AID)
    p.write_bytes(p.read_bytes()[:-10])
    assert c.get(AID) is None and not p.exists() and c.corrupt == 1
    c.put(AID, b"y" * 1000)
    raw = bytearray(p.read_bytes())
    raw[-1] ^= 0xFF
    p.write_bytes(bytes(raw))
    assert c.get(AID) is None


def test_bad_ids_never_reach_the_disk(tmp_path):
    c = AssetCache(tmp_path)
    for bad in ("../../etc/passwd", "ABCDEF0123456789", "abc", "0" * 65, "0123456789abcdef/..", ""):
        with pytest.raises(InvalidAssetId):
            c.get(bad)


def test_lru_eviction_keeps_recent(tmp_path):
    c = AssetCache(tmp_path, max_bytes=3000)
    ids = [f"{i:032x}" for i in range(5)]
    for i, aid in enumerate(ids):
        c.put(aid, b"z" * 900)
        os.utime(c.path(aid), (1000 + i, 1000 + i))
        if i == 1:
            c.get(ids[0])  # touch: now the most recent of the first two
            os.utime(c.path(ids[0]), (1500, 1500))
    assert c.total_bytes <= 3000
    assert c.get(ids[0]) is not None and c.get(ids[4]) is not None
    assert c.get(ids[1]) is None


def test_stale_temp_files_are_removed_on_start_live_ones_kept(tmp_path):
    (tmp_path / "01").mkdir()
    stale = tmp_path / "01" / (AID + ".abc.tmp")
    live = tmp_path / "01" / (AID + ".def.tmp")
    stale.write_bytes(b"half")
    live.write_bytes(b"being written by another process")
    os.utime(stale, (time.time() - 7200, time.time() - 7200))
    AssetCache(tmp_path)
    assert not stale.exists() and live.exists()


class CountingBake:
    """A bake that takes ``seconds`` and counts how often it ran (``calls``)."""

    def __init__(self, result: bytes, seconds: float):
        self.result, self.seconds, self.calls = result, seconds, 0

    async def __call__(self) -> bytes:
        self.calls += 1
        await asyncio.sleep(self.seconds)
        return self.result


def test_single_flight_under_50_concurrent_requests(tmp_path):
    c = AssetCache(tmp_path)
    bake = CountingBake(b"baked", 0.05)

    async def main():
        return await asyncio.gather(*(c.get_or_bake(AID, bake) for _ in range(50)))

    results = asyncio.run(main())
    assert bake.calls == 1 and c.bakes == 1 and all(r == b"baked" for r in results)
    assert c.get(AID) == b"baked"


def test_failed_bake_writes_nothing_and_can_retry(tmp_path):
    c = AssetCache(tmp_path)

    async def boom():
        raise RuntimeError("worker died")

    async def ok():
        return b"fine"

    async def main():
        res = await asyncio.gather(*(c.get_or_bake(AID, boom) for _ in range(5)), return_exceptions=True)
        assert all(isinstance(r, RuntimeError) for r in res)
        assert not c.path(AID).exists()
        return await c.get_or_bake(AID, ok)

    assert asyncio.run(main()) == b"fine"


def test_two_caches_on_one_folder_bake_an_asset_once(tmp_path):
    """Server processes sharing a cache folder (serve --processes): the bake lock makes the second
    wait for the first one's file instead of baking it again, and frees the lock file after."""
    a, b = AssetCache(tmp_path), AssetCache(tmp_path)
    calls = []

    def baker(name):
        async def bake():
            calls.append(name)
            await asyncio.sleep(0.3)
            return b"baked by " + name.encode()
        return bake

    async def main():
        first = asyncio.create_task(a.get_or_bake(AID, baker("a")))
        await asyncio.sleep(0.05)  # a holds the lock and is baking
        return await asyncio.gather(first, b.get_or_bake(AID, baker("b")))

    assert asyncio.run(main()) == [b"baked by a", b"baked by a"]
    assert calls == ["a"] and a.bakes == 1 and b.bakes == 0
    assert not list(tmp_path.rglob("*.lock"))


def test_a_cancelled_bake_waiting_on_the_lock_leaves_it_to_its_holder(tmp_path):
    a, b = AssetCache(tmp_path), AssetCache(tmp_path, abandon_grace=0.0)

    async def slow():
        await asyncio.sleep(0.4)
        return b"slow"

    async def main():
        first = asyncio.create_task(a.get_or_bake(AID, slow))
        await asyncio.sleep(0.05)
        waiter = asyncio.create_task(b.get_or_bake(AID, slow))
        await asyncio.sleep(0.1)
        waiter.cancel()  # its only waiter went: the bake waiting on the lock is abandoned at once
        await asyncio.gather(waiter, return_exceptions=True)
        assert b.pending == 0
        return await first

    assert asyncio.run(main()) == b"slow"
    assert b.get(AID) == b"slow" and not list(tmp_path.rglob("*.lock"))


def test_a_request_back_within_the_grace_gets_the_bake_its_cancelled_one_started(tmp_path):
    """A websocket camera update cancels the one bake its producer awaited; the next producer
    (the camera barely moved, or the client asked again) finds that bake still going."""
    c = AssetCache(tmp_path, abandon_grace=0.5)
    bake = CountingBake(b"baked once", 0.3)

    async def main():
        first = asyncio.create_task(c.get_or_bake(AID, bake))
        await asyncio.sleep(0.05)
        first.cancel()
        await asyncio.gather(first, return_exceptions=True)
        assert c.pending == 1  # nobody waits, but it is kept for the grace
        await asyncio.sleep(0.05)
        return await c.get_or_bake(AID, bake)

    assert asyncio.run(main()) == b"baked once"
    assert bake.calls == 1 and c.bakes == 1 and c.get(AID) == b"baked once"


def test_a_bake_nobody_comes_back_for_is_stopped_after_the_grace(tmp_path):
    c = AssetCache(tmp_path, abandon_grace=0.2)
    finished = []

    async def slow():
        await asyncio.sleep(1.0)
        finished.append(True)
        return b"late"

    async def main():
        w = asyncio.create_task(c.get_or_bake(AID, slow))
        await asyncio.sleep(0.05)
        w.cancel()
        await asyncio.gather(w, return_exceptions=True)
        await asyncio.sleep(0.1)
        assert c.pending == 1  # within the grace
        # a waiter that comes and goes again restarts the grace from its own leaving
        again = asyncio.create_task(c.get_or_bake(AID, slow))
        await asyncio.sleep(0.05)
        again.cancel()
        await asyncio.gather(again, return_exceptions=True)
        await asyncio.sleep(0.1)   # the first leaving's grace is over, the second's is not
        assert c.pending == 1
        await asyncio.sleep(0.2)
        assert c.pending == 0      # stopped
        await asyncio.sleep(1.0)   # past when it would have finished

    asyncio.run(main())
    assert not finished and c.get(AID) is None
    with pytest.raises(ValueError, match="abandon_grace"):
        AssetCache(tmp_path, abandon_grace=-1)
