"""Plant generation and import speed.

    .venv/bin/python bench/bench_plants.py [--repeat 5]

Prints a markdown table: triangles, median / min time per preset (generator)
and per ez-tree model (importer, when ../shared/models is present).
"""
from __future__ import annotations

import argparse
import platform
import statistics
import time
from pathlib import Path

from shared.plant.generator import generate
from shared.plant.species import PRESETS

MODELS = Path(__file__).resolve().parents[2] / "shared" / "models" / "ez-tree"


def timed(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return out, statistics.median(times), min(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {platform.python_version()}")
    print("\n| model | source | triangles | branches | median ms | min ms | triangles / s |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name in PRESETS:
        for detail in (1.0, 2.0) if name == "oak" else (1.0,):
            m, med, best = timed(lambda: generate(name, seed=0, detail=detail), args.repeat)
            label = name if detail == 1.0 else f"{name} (detail {detail:g})"
            print(f"| {label} | generator | {m.n_triangles:,} | {m.n_branches:,} | {med * 1e3:.0f} | {best * 1e3:.0f} "
                  f"| {m.n_triangles / med / 1e6:.2f} M |")
    if MODELS.is_dir():
        from shared.plant.importer import load_model
        for path in sorted(MODELS.glob("*.obj")):
            m, med, best = timed(lambda: load_model(path), max(1, args.repeat // 2))
            print(f"| {path.stem} | ez-tree OBJ import | {m.n_triangles:,} | {m.n_branches:,} | {med * 1e3:.0f} "
                  f"| {best * 1e3:.0f} | {m.n_triangles / med / 1e6:.2f} M |")


if __name__ == "__main__":
    main()
