"""Tile selection cost along a 10 km flight over an unbounded world, and along the moving viewers' walk.

    .venv/bin/python bench/bench_tiles.py [--steps 500] [--length 10000] [--tile-size 50]

The camera flies a straight line of ``--length`` metres in ``--steps`` frames, weaving
(yaw +-25 degrees), rising and falling between 2 and 62 m and pitching slightly down,
with each frame's Selection passed back as ``previous`` (as a client does). Two flights:
one from the origin and one from x = 1e6 m, to show that cost does not depend on where
the camera is. Per flight it reports the time per ``select_tiles`` call (p50 / p99, after
a 10-frame warm-up), the tiles per class per frame (mean, min-max), and tracemalloc's
peak per call and the memory still held after each call (the Selection kept for the next
frame), averaged over the first and the last 100 frames: a leak or growing cache would
show as last > first. Timing and memory run as separate flights so that tracemalloc's
overhead does not enter the timings. The memory flight is flown twice and the table shows
the second: in the first, small tuples freed into CPython's free lists (up to 2000 per
size) still count as held, so "held" climbs by ~100 KiB and then stays flat; the first
pass's numbers are printed under the table. A third row walks the route of bench_server.py's
moving viewers (mixed-300's fly-through path, there and back, within the world's extent) in 1 m
steps, what a viewer at 10 m/s sends at 10 camera updates a second, with their camera (1024 x 768,
far plane 600 m): the selections a server makes for them.
"""
from __future__ import annotations

import argparse
import math
import platform
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_server import FOV, VIEWPORT, WORLD, Route  # noqa: E402

from shared.world.spec import load_world  # noqa: E402
from shared.world.tiles import CameraView, Lod, LodConfig, select_tiles  # noqa: E402


def flight(x0: float, steps: int, length: float):
    """CameraView per frame: (steps,) cameras along +x (slightly +z) from (x0, ., 0)."""
    for i in range(steps):
        t = i / max(steps - 1, 1)
        yaw = math.radians(20.0 + 25.0 * math.sin(2 * math.pi * 3 * t))
        pitch = math.radians(-4.0 - 3.0 * math.sin(2 * math.pi * 5 * t))
        pos = (x0 + length * t * math.cos(math.radians(20)), 32.0 + 30.0 * math.sin(2 * math.pi * 2 * t),
               length * t * math.sin(math.radians(20)))
        d = (math.cos(pitch) * math.cos(yaw), math.sin(pitch), math.cos(pitch) * math.sin(yaw))
        yield CameraView(pos, d, fov_y=60.0, viewport=(1920, 1080), far=3000.0)


def walk(step: float = 1.0, far: float = 600.0):
    """CameraView every ``step`` metres along bench_server's route for moving viewers, there and back."""
    route = Route()
    for s in np.arange(0.0, 2 * route.length, step):
        yield CameraView(*route.at(s), FOV, VIEWPORT, far)


def run(cams: list, tile_size: float, extent, config: LodConfig):
    steps, prev = len(cams), None
    for c in cams[:10]:  # warm-up: numpy's first calls allocate caches
        prev = select_tiles(c, tile_size, extent, config, prev)
    prev, times, counts = None, [], []
    for c in cams:
        t = time.perf_counter()
        prev = select_tiles(c, tile_size, extent, config, prev)
        times.append(time.perf_counter() - t)
        counts.append([prev.counts()[lod] for lod in Lod])
    peak, held = np.zeros((2, steps)), np.zeros((2, steps))  # preallocated: not traced as growth
    tracemalloc.start()
    for p in range(2):  # pass 0 fills CPython's free lists, which tracemalloc counts as held
        prev = None
        for i, c in enumerate(cams):
            tracemalloc.reset_peak()
            base = tracemalloc.get_traced_memory()[0]
            prev = select_tiles(c, tile_size, extent, config, prev)
            cur, top = tracemalloc.get_traced_memory()
            peak[p, i], held[p, i] = top - base, cur
    tracemalloc.stop()
    n = min(100, steps)
    return dict(times=np.array(times) * 1e3, counts=np.array(counts),
                peak=peak[:, :n].mean(1) / 1024, peak_last=peak[:, -n:].mean(1) / 1024,
                held=held[:, :n].mean(1) / 1024, held_last=held[:, -n:].mean(1) / 1024)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=500)
    ap.add_argument("--length", type=float, default=10000.0)
    ap.add_argument("--tile-size", type=float, default=50.0)
    args = ap.parse_args()
    config = LodConfig()
    print(f"command: {' '.join([Path(sys.executable).name, *sys.argv])}")
    print(f"python {platform.python_version()}, numpy {np.__version__}, {platform.machine()} "
          f"({platform.processor() or 'cpu'}); tile_size {args.tile_size} m, {args.steps} steps over "
          f"{args.length / 1000:g} km, 1920x1080, fov_y 60, far 3000 m")
    print(f"config: {config}\n")
    print("| flight | p50 ms | p99 ms | NEAR | MIDDLE | FAR | HORIZON | total | "
          "peak KiB/call first 100 | last 100 | held KiB first 100 | last 100 |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    notes = []
    world = load_world(WORLD)
    flights = [(f"x = {x0:g} m", list(flight(x0, args.steps, args.length)), args.tile_size, None) for x0 in (0.0, 1e6)]
    flights.append((f"{WORLD} moving viewers' walk, 1 m steps, {VIEWPORT[0]}x{VIEWPORT[1]}, far 600 m",
                    list(walk()), world.tile_size, world.extent))
    for name, cams, tile_size, extent in flights:
        r = run(cams, tile_size, extent, config)
        c = r["counts"]
        per = [f"{m:.0f} ({lo}-{hi})" for m, lo, hi in
               zip(c.mean(0), c.min(0), c.max(0))]
        tot = c.sum(1)
        print(f"| {name} | {np.percentile(r['times'], 50):.2f} | {np.percentile(r['times'], 99):.2f} | "
              f"{' | '.join(per)} | {tot.mean():.0f} ({tot.min()}-{tot.max()}) | "
              f"{r['peak'][1]:.0f} | {r['peak_last'][1]:.0f} | {r['held'][1]:.0f} | {r['held_last'][1]:.0f} |")
        notes.append(f"{name}, first pass: peak {r['peak'][0]:.0f} -> {r['peak_last'][0]:.0f} KiB, "
                     f"held {r['held'][0]:.0f} -> {r['held_last'][0]:.0f} KiB")
    print("\nmemory columns: second pass of the flight under tracemalloc; " + "; ".join(notes))


if __name__ == "__main__":
    main()
