"""Implicit forest placement speed, encoding size and memory.

    .venv/bin/python bench/bench_placement.py [--repeat 3]

Prints markdown tables: per world, positions per second generated tile by
tile (``plants_in_tile``, every tile of the world in rows, from cold block
caches in each run) and counted over the whole world (``count_plants``), tile
time p50 / p99, bytes per plant of encoded instance tiles; then count_plants
time for forest-1000 and the peak traced memory of counting forest-1000
against holding all its positions (and of counting 1 km^2 of the endless
world, about ten times as many plants, to show that counting stays flat).
"""
from __future__ import annotations

import argparse
import os
import platform
import shlex
import sys
import time
import tracemalloc

import numpy as np

from shared.wire.instances import encode_instances
from shared.world.placement import (
    _mask_chunk,
    _tile_block,
    count_plants,
    plants_in_tile,
    tiles_in_region,
)
from shared.world.spec import BUILTIN_WORLDS

# Tiles timed per world: all of a bounded world's tiles, a 6 x 6 block far out
# (tile 100000, -250000 onwards) for the endless one.
FAR = (100_000, -250_000)
BIG = (0.0, 0.0, 1000.0, 1000.0)  # 1 km^2 of the endless world, for the memory check


def world_tiles(world):
    if world.extent is not None:
        return list(tiles_in_region(world))
    return [(FAR[0] + i, FAR[1] + k) for k in range(6) for i in range(6)]


def region_of(world):
    if world.extent is not None:
        return None
    ts = world.tile_size
    return (FAR[0] * ts, FAR[1] * ts, (FAR[0] + 6) * ts, (FAR[1] + 6) * ts)


def bench_world(world, repeat):
    tiles = world_tiles(world)
    plants_in_tile(world, *tiles[0])  # warm the per-world caches
    times = np.empty((repeat, len(tiles)))
    sizes = 0
    encoded = 0
    for r in range(repeat):
        _tile_block.cache_clear()  # a tile that shares a cached block is timed as such, never a whole run
        for k, (tx, tz) in enumerate(tiles):
            t = time.perf_counter()
            p = plants_in_tile(world, tx, tz)
            times[r, k] = time.perf_counter() - t
            if r == 0:
                sizes += len(p)
                encoded += len(encode_instances(world, tx, tz, p))
    best = times.min(axis=0)  # per tile, the least disturbed run
    block = []
    for _ in range(repeat):
        t = time.perf_counter()
        c = count_plants(world, region_of(world))
        block.append(time.perf_counter() - t)
    assert sum(c.values()) == sizes, "block and tile generation disagree"
    return dict(tiles=len(tiles), plants=sizes, per_tile=sizes / best.sum(),
                per_block=sizes / min(block), p50=np.percentile(best, 50), p99=np.percentile(best, 99),
                bpp=encoded / max(sizes, 1))


def peak_memory(fn):
    tracemalloc.start()
    tracemalloc.reset_peak()
    out = fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return out, peak


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print("$ " + shlex.join([".venv/bin/python", *sys.argv]))
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, numpy {np.__version__}; single thread\n")

    print("| world | tiles | positions | tile by tile, positions / s | whole-world count, positions / s "
          "| tile p50 ms | tile p99 ms | encoded bytes / plant |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for name in ("mixed-300", "forest-1000", "small-forest-300", "endless"):
        r = bench_world(BUILTIN_WORLDS[name], args.repeat)
        label = name if name != "endless" else f"endless (tiles {FAR[0]}.., {FAR[1]}..)"
        print(f"| {label} | {r['tiles']} | {r['plants']:,} | {r['per_tile'] / 1e6:.2f} M "
              f"| {r['per_block'] / 1e6:.2f} M | {r['p50'] * 1e3:.1f} | {r['p99'] * 1e3:.1f} | {r['bpp']:.3f} |")

    forest = BUILTIN_WORLDS["forest-1000"]
    runs = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        counts = count_plants(forest)
        runs.append(time.perf_counter() - t)
    total = sum(counts.values())
    # Cold caches for both, so the mask chunks they build count too.
    _mask_chunk.cache_clear()
    _, peak_count = peak_memory(lambda: count_plants(forest))
    _mask_chunk.cache_clear()
    held, peak_hold = peak_memory(lambda: [plants_in_tile(forest, tx, tz) for tx, tz in tiles_in_region(forest)])
    endless = BUILTIN_WORLDS["endless"]
    _mask_chunk.cache_clear()
    big, peak_big = peak_memory(lambda: count_plants(endless, BIG))
    held_bytes = sum(p.positions.nbytes + p.rotation.nbytes + p.scale.nbytes + p.species.nbytes for p in held)
    print(f"\n| forest-1000 | value |\n|---|---:|")
    print(f"| positions (count_plants) | {total:,} ({', '.join(f'{k} {v:,}' for k, v in counts.items())}) |")
    print(f"| count_plants time, best of {args.repeat} | {min(runs):.2f} s |")
    print(f"| peak traced memory, count_plants | {peak_count / 2**20:.1f} MiB |")
    print(f"| peak traced memory, holding all positions | {peak_hold / 2**20:.1f} MiB "
          f"(arrays {held_bytes / 2**20:.1f} MiB) |")
    print(f"| for scale: peak traced memory, count_plants of endless over {BIG} "
          f"({sum(big.values()):,} positions) | {peak_big / 2**20:.1f} MiB |")


if __name__ == "__main__":
    main()
