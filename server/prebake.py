"""Batch pre-bake: fill the cache for a region of a world.

``plan()`` lists the assets (species models and clouds, then far and horizon
tiles of the asked levels), ``run()`` bakes what the cache lacks with a
progress bar, skipping what is there (so a stopped run resumes), and writes a
summary. The work item is :func:`server.jobs.run` on plain data, so the same
plan runs on a Dask cluster with ``--dask SCHEDULER`` (the ``cluster`` extra:
``pip install -e ".[cluster]"``).
"""
from __future__ import annotations

import asyncio
import json
import math
import sys
import time
from pathlib import Path

from tqdm import tqdm

from shared.world.spec import WorldSpec
from shared.world.tiles import MAX_LEVEL, TileKey

from .bakery import Bakery
from .cache import AssetCache
from .forest import Forest


def plan(forest: Forest, world: WorldSpec, region, levels) -> list[tuple[str, dict]]:
    """(asset id, recipe) pairs in dependency order: species assets first."""
    items = []
    forest.tile_id_memory = max(forest.tile_id_memory, 1 << 62)  # the plan's tiles must stay known until baked
    for s in forest.species(world):
        for aid in (s.model, *s.chain):
            items.append((aid, forest.recipe(aid)))
    x0, z0, x1, z1 = region
    for level in levels:
        side = world.tile_size * (1 << level)
        for tx in range(int(x0 // side), int(-(-x1 // side))):
            for tz in range(int(z0 // side), int(-(-z1 // side))):
                key = TileKey(level, tx, tz)
                for kind in ("far", "horizon"):
                    aid = forest.tile_asset_id(world, key, kind)
                    items.append((aid, forest.recipe(aid)))
    return items


async def run_local(forest: Forest, items, progress) -> dict:
    """Bake the ``items`` the cache lacks through the forest's bakery, species assets before tiles.

    Returns {baked, skipped, failed}; a failure is counted and the run goes on."""
    done = skipped = failed = 0
    sem = asyncio.Semaphore(max(1, forest.bakery.workers))

    async def one(aid, recipe):
        nonlocal done, skipped, failed
        if await asyncio.to_thread(forest.cache.get, aid) is not None:  # checks the checksum too
            skipped += 1
        else:
            async with sem:
                try:
                    await forest.asset(aid)
                    done += 1
                except Exception as err:  # keep going; the summary lists the failure count
                    failed += 1
                    tqdm.write(f"failed {recipe['kind']} {aid}: {err}")
        progress.update(1)

    species = [i for i in items if i[1]["kind"] in ("model", "cloud")]
    tiles = [i for i in items if i[1]["kind"] not in ("model", "cloud")]
    await asyncio.gather(*(one(a, r) for a, r in species))  # tiles need the coarse clouds
    await asyncio.gather(*(one(a, r) for a, r in tiles))
    return {"baked": done, "skipped": skipped, "failed": failed}


def run_dask(forest: Forest, items, scheduler, progress, poll: float = 1.0) -> dict:
    """Bake the ``items`` the cache lacks on the Dask cluster at ``scheduler`` (an address such as
    ``tcp://host:8786``, or a cluster object), species assets before tiles.

    Each bake is one task of :func:`server.jobs.run` on plain data; each coarse cloud a tile needs
    is scattered to the cluster once. Results come back to this process and go into its cache, so
    the workers share no disk. A worker that dies mid-bake has its task run again elsewhere by the
    scheduler (up to ``distributed.scheduler.allowed-failures`` times, then the asset is reported
    failed); workers leaving or joining are reported as seen, every ``poll`` s at the latest.
    Returns {baked, skipped, failed}, as :func:`run_local`."""
    from dask.distributed import Client, wait  # optional dependency: the `cluster` extra

    from . import jobs
    # Messages on stderr with the bar: stdout carries the command's JSON summary.
    done = failed = 0
    pending = [(a, r) for a, r in items if a not in forest.cache]
    skipped = len(items) - len(pending)
    progress.update(skipped)
    with Client(scheduler) as client:
        workers = set(client.nthreads())
        tqdm.write(f"dask: {len(workers)} workers, {sum(client.nthreads().values())} threads "
                   f"at {client.scheduler.address}", file=sys.stderr)
        for stage in (("model", "cloud"), ("far", "horizon")):
            batch = [(a, r) for a, r in pending if r["kind"] in stage]
            coarse = {d for _, r in batch for d in r.get("coarse", [])}
            scattered = {d: client.scatter(forest.cache.get(d), broadcast=True) for d in sorted(coarse)}
            futures = {client.submit(jobs.run, r, {d: scattered[d] for d in r.get("coarse", [])},
                                     key=f"bake-{r['kind']}-{aid}", pure=False): (aid, r) for aid, r in batch}
            left = set(futures)
            while left:
                finished, left = _wait_some(wait, left, poll)
                for fut in finished:
                    aid, recipe = futures[fut]
                    try:
                        forest.cache.put(aid, fut.result())
                        done += 1
                    except Exception as err:  # keep going; the summary counts the failures
                        failed += 1
                        tqdm.write(f"failed {recipe['kind']} {aid}: {type(err).__name__}: {err}", file=sys.stderr)
                    progress.update(1)
                now = set(client.nthreads())
                for w in sorted(workers - now):
                    tqdm.write(f"dask: worker {w} left; the scheduler runs its bakes again on the others", file=sys.stderr)
                for w in sorted(now - workers):
                    tqdm.write(f"dask: worker {w} joined", file=sys.stderr)
                workers = now
    return {"baked": done, "skipped": skipped, "failed": failed}


def _wait_some(wait, futures, timeout: float):
    """(finished, not finished) futures once one finishes or ``timeout`` s pass."""
    try:
        return wait(futures, timeout=timeout, return_when="FIRST_COMPLETED")
    except TimeoutError:
        return set(), futures


def prebake(world: WorldSpec, cache: AssetCache, region=None, levels=(0, 1), workers: int = 1,
            dask: str | None = None, summary_path: str | Path | None = None, wire: str = "compact") -> dict:
    """Fill ``cache`` with the assets of ``region`` (x0, z0, x1, z1 metres; default the world's extent)
    at pyramid ``levels``; returns the summary (also written to ``summary_path`` when given).

    Raises ValueError for a bad region or levels, or more than 100,000 tiles."""
    if region is None:
        if world.extent is None:
            raise ValueError("an unbounded world needs --region x0,z0,x1,z1")
        region = world.extent
    if len(region) != 4 or not all(math.isfinite(v) for v in region):
        raise ValueError(f"region {region!r} must be four finite numbers")
    x0, z0, x1, z1 = region
    if not (x0 < x1 and z0 < z1):
        raise ValueError(f"region {region!r} is empty or inverted")
    if world.extent is not None:  # tiles outside a bounded world hold nothing to bake
        ex0, ez0, ex1, ez1 = world.extent
        x0, z0, x1, z1 = max(x0, ex0), max(z0, ez0), min(x1, ex1), min(z1, ez1)
        if not (x0 < x1 and z0 < z1):
            raise ValueError(f"region {tuple(region)} lies outside the world's extent {world.extent}")
        region = (x0, z0, x1, z1)
    if not levels or any(not isinstance(lv, int) or not 0 <= lv <= MAX_LEVEL for lv in levels):
        raise ValueError(f"levels {levels!r} must be integers within 0..{MAX_LEVEL}")
    n_tiles = sum(math.ceil((x1 - x0) / (world.tile_size * 2**lv) + 1) * math.ceil((z1 - z0) / (world.tile_size * 2**lv) + 1)
                  for lv in levels)
    if n_tiles > 100_000:
        raise ValueError(f"region and levels give about {n_tiles:,} tiles; pre-bake at most 100,000 per run")
    bakery = Bakery(workers)
    try:
        forest = Forest(world, cache, bakery, wire=wire)
        items = plan(forest, world, region, levels)
        t0 = time.perf_counter()
        with tqdm(total=len(items), desc=f"prebake {world.name}", unit="asset", smoothing=0.1) as bar:
            if dask:
                counts = run_dask(forest, items, dask, bar)
            else:
                counts = asyncio.run(run_local(forest, items, bar))
    finally:
        bakery.close()
    summary = {"world": world.name, "world_id": world.id, "region": list(region), "levels": list(levels),
               "assets": len(items), **counts, "seconds": round(time.perf_counter() - t0, 2),
               "cache_dir": str(cache.root), "cache_bytes": cache.total_bytes}
    if summary_path:
        Path(summary_path).write_text(json.dumps(summary, indent=2))
    return summary
