"""Implicit forest placement speed, encoding size and memory.

    PYTHONPATH=. .venv/bin/python bench/bench_placement.py [--repeat 3] [--against main] [--heap] [--quick]

Prints markdown tables: per world, positions per second generated tile by
tile (``plants_in_tile``, every tile of the world in rows, from cold block
caches in each run) and counted over the whole world (``count_plants``), tile
time p50 / p99, bytes per plant of encoded instance tiles; then count_plants
time for forest-1000 and the peak traced memory of counting forest-1000
against holding all its positions (and of counting 1 km^2 of the endless
world, about ten times as many plants, to show that counting stays flat).

``--against REV`` first prints old against new: the ``shared`` package of git
revision REV is loaded into this process beside the imported one (this
checkout's with PYTHONPATH=.; the table names its path), and both
generate every tile of mixed-300, forest-1000 and endless tile by tile and
count them, alternating round by round (the machine's 2 cores are shared, so
only ratios within a run mean much), in plants per CPU second of this
process (time.process_time), best of --repeat rounds. ``--heap`` then runs the
working tree's tile-by-tile generation in two fresh processes, with and
without :func:`shared.world.heap.keep_freed_memory`, and prints their user
and system CPU time and minor page faults. ``--quick`` stops there.
"""
from __future__ import annotations

import argparse
import atexit
import importlib
import io
import json
import os
import platform
import shlex
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
import tracemalloc
from pathlib import Path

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


def load_revision(rev):
    """(placement, BUILTIN_WORLDS) of the ``shared`` package at git revision rev,
    imported beside the current one: its modules are swapped out of
    sys.modules while it imports, so each copy keeps its own classes."""
    root = Path(__file__).resolve().parents[1]
    data = subprocess.run(["git", "archive", rev, "shared"], cwd=root, capture_output=True, check=True).stdout
    where = tempfile.mkdtemp(prefix="bench_placement_")
    atexit.register(shutil.rmtree, where, True)
    tarfile.open(fileobj=io.BytesIO(data)).extractall(where, filter="data")
    ours = {k: sys.modules.pop(k) for k in list(sys.modules) if k == "shared" or k.startswith("shared.")}
    sys.path.insert(0, where)
    try:
        placement = importlib.import_module("shared.world.placement")
        spec = importlib.import_module("shared.world.spec")
    finally:
        for k in [k for k in sys.modules if k == "shared" or k.startswith("shared.")]:
            del sys.modules[k]
        sys.modules.update(ours)
        sys.path.remove(where)
    return placement, spec.BUILTIN_WORLDS


def against(rev, repeat):
    """Old (revision rev) against new, alternating: tile by tile and counted, plants / CPU s."""
    import shared.world.placement as new
    old, old_worlds = load_revision(rev)
    variants = (("old", old, old_worlds), ("new", new, BUILTIN_WORLDS))
    print(f"old = {rev}, new = {Path(new.__file__).parents[2]}; plants per CPU second, "
          f"best of {repeat} alternating rounds\n")
    print("| world | positions | tile by tile, old | tile by tile, new | new / old "
          "| whole-world count, old | whole-world count, new | new / old |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for name in ("mixed-300", "forest-1000", "endless"):
        best = {(tag, what): float("inf") for tag, _, _ in variants for what in ("tiles", "count")}
        sizes = set()
        for _ in range(repeat):
            for tag, placement, worlds in variants:
                world = worlds[name]
                placement._tile_block.cache_clear()  # every round from cold blocks, as in bench_world
                t = time.process_time()
                n = sum(len(placement.plants_in_tile(world, tx, tz)) for tx, tz in world_tiles(world))
                best[tag, "tiles"] = min(best[tag, "tiles"], time.process_time() - t)
                t = time.process_time()
                c = placement.count_plants(world, region_of(world))
                best[tag, "count"] = min(best[tag, "count"], time.process_time() - t)
                sizes |= {n, sum(c.values())}
        assert len(sizes) == 1, f"{name}: old and new, tiles and counts disagree: {sizes}"
        n = sizes.pop()
        rate = {k: n / v / 1e6 for k, v in best.items()}
        print(f"| {name} | {n:,} | {rate['old', 'tiles']:.2f} M | {rate['new', 'tiles']:.2f} M "
              f"| {rate['new', 'tiles'] / rate['old', 'tiles']:.2f} | {rate['old', 'count']:.2f} M "
              f"| {rate['new', 'count']:.2f} M | {rate['new', 'count'] / rate['old', 'count']:.2f} |")
    print()


# One tile-by-tile pass (after a warm-up pass) in a fresh process: argv world
# name, "keep" or "default", tiles as JSON. "keep" calls keep_freed_memory first, as
# the server's processes do; "default" leaves glibc's thresholds alone.
HEAP_CHILD = """
import json, resource, sys
import shared.world.heap as heap
if sys.argv[2] == "keep":
    heap.keep_freed_memory()
from shared.world import placement
from shared.world.spec import BUILTIN_WORLDS
world, tiles = BUILTIN_WORLDS[sys.argv[1]], json.loads(sys.argv[3])
for run in range(2):
    placement._tile_block.cache_clear()
    r0 = resource.getrusage(resource.RUSAGE_SELF)
    n = sum(len(placement.plants_in_tile(world, tx, tz)) for tx, tz in tiles)
    r1 = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps([n, r1.ru_utime - r0.ru_utime, r1.ru_stime - r0.ru_stime, r1.ru_minflt - r0.ru_minflt]))
"""


def heap_effect():
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]))
    print("tile by tile in a fresh process, the second of two passes, with glibc's thresholds "
          "(default) and with keep_freed_memory (keep)\n")
    print("| world | thresholds | user CPU ms | system CPU ms | minor faults | plants / CPU s |")
    print("|---|---|---:|---:|---:|---:|")
    for name in ("mixed-300", "forest-1000", "endless"):
        tiles = json.dumps(world_tiles(BUILTIN_WORLDS[name]))
        for mode in ("default", "keep"):
            out = subprocess.run([sys.executable, "-c", HEAP_CHILD, name, mode, tiles], env=env, cwd=root,
                                 capture_output=True, text=True, check=True).stdout
            n, user, system, faults = json.loads(out)
            print(f"| {name} | {mode} | {user * 1e3:.0f} | {system * 1e3:.0f} | {faults:,} "
                  f"| {n / (user + system) / 1e6:.2f} M |")
    print()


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
    ap.add_argument("--against", metavar="REV", help="also time the shared package of git revision REV")
    ap.add_argument("--heap", action="store_true", help="also compare glibc's heap thresholds (fresh processes)")
    ap.add_argument("--quick", action="store_true", help="only the --against and --heap tables")
    args = ap.parse_args()
    from shared.world.heap import keep_freed_memory
    keep_freed_memory()  # as the server's processes do
    print("$ " + shlex.join([".venv/bin/python", *sys.argv]))
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"python {platform.python_version()}, numpy {np.__version__}; single thread; "
          f"load average {os.getloadavg()[0]:.1f}\n")
    if args.against:
        against(args.against, args.repeat)
    if args.heap:
        heap_effect()
    if args.quick:
        return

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
