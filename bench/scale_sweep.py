"""Scale sweep: the same camera path over worlds of 0.1, 1, 10 and 100 km^2 and an unbounded one.

    .venv/bin/python bench/scale_sweep.py [--frames 8] [--size 512x384]

Each world is mixed-300's species mix and terrain over a larger square. The
path (a 250 m flight at 30 m inside the smallest world) is the same for all,
so anything that grows with the world's size shows as a ratio above 1:
frame time, client memory (RSS), server memory (RSS of the server and its
bake workers), bytes streamed. Goal: within 20% of the smallest world.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from client.app import ForestClient
from client.local_server import LocalServer
from client.headless import rss_mb
from client.renderer import RenderOptions
from shared.render.camera import Camera
from shared.gl.context import create_context
from shared.render.lighting import Light
from shared.gl.target import OffscreenTarget
from shared.world.terrain import height
from shared.world.spec import load_world

OUT = Path(__file__).resolve().parents[1] / "docs" / "img" / "results"


def tree_rss(pid: int) -> float:
    """MiB of a process and its children."""
    import subprocess
    pids = [str(pid)] + subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout.split()
    total = 0
    for p in pids:
        try:
            for line in open(f"/proc/{p}/status"):
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1])
        except OSError:
            pass
    return total / 1024


def measure_one(wfile: Path, label: str, frames: int, size, far: float) -> dict:
    """Run in a process of its own, so the client's RSS is this world's alone."""
    from shared.world.spec import WorldSpec
    world = WorldSpec.from_json(wfile.read_text())
    ctx = create_context(window=False)
    with LocalServer(wfile.with_suffix(".log"), world=str(wfile), workers=1) as server:
        client = ForestClient(server.url, ctx)
        client.wait_ready(timeout=900)
        server_pid = server.pid
        target = OffscreenTarget(ctx, size, samples=0)
        times, mem_c, mem_s = [], [], []
        for i in range(frames):
            x = -125.0 + 250.0 * i / max(frames - 1, 1)
            y = float(height(world, x, 0.0)) + 30.0
            cam = Camera(position=(x, y, -20.0), target=(x + 60.0, y - 12.0, 40.0), fov=60, near=0.3, far=far)
            deadline = time.time() + 600
            client.update(cam, size, far)
            while not client.complete() and time.time() < deadline:
                time.sleep(0.05)
                client.update(cam, size, far)
            for _ in range(2):  # a first draw pays for its instance buffers: the second is timed
                target.use(clear=(0, 0, 0, 1))
                ctx.finish()  # llvmpipe draws asynchronously: nothing before may land in the timing
                t0 = time.perf_counter()
                client.render(cam, Light(), size[0] / size[1], RenderOptions(), size[1] / (2 * np.tan(np.radians(30))))
                ctx.finish()
            times.append((time.perf_counter() - t0) * 1e3)
            mem_c.append(rss_mb())
            mem_s.append(tree_rss(server_pid))
        row = {"world": label, "frame_ms": float(np.median(times)), "client_mb": float(np.max(mem_c)),
               "server_mb": float(np.max(mem_s)), "streamed_mb": client.stream.bytes_received / 1e6}
        target.release()
        client.close()
    return row


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--size", default="512x384")
    ap.add_argument("--far", type=float, default=1500.0)
    ap.add_argument("--one", nargs=2, metavar=("WORLD_JSON", "LABEL"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    size = tuple(int(v) for v in args.size.split("x"))
    if args.one:
        print("ROW " + json.dumps(measure_one(Path(args.one[0]), args.one[1], args.frames, size, args.far)))
        return
    base = load_world("mixed-300")
    worlds = []
    for km2 in (0.1, 1.0, 10.0, 100.0):
        half = 500.0 * np.sqrt(km2)
        worlds.append((f"{km2:g} km^2", replace(base, name=f"sweep-{km2:g}", extent=(-half, -half, half, half))))
    worlds.append(("unbounded", replace(base, name="sweep-endless", extent=None)))
    print(f"command: {' '.join(sys.argv)}\n", flush=True)
    rows = []
    tmp = Path(tempfile.mkdtemp())
    import subprocess
    for label, world in worlds:
        wfile = tmp / f"{world.name}.json"
        wfile.write_text(world.to_json(indent=1))
        out = subprocess.run([sys.executable, __file__, "--one", str(wfile), label, "--frames", str(args.frames),
                              "--size", args.size, "--far", str(args.far)], capture_output=True, text=True)
        line = [l for l in out.stdout.splitlines() if l.startswith("ROW ")]
        if not line:
            raise RuntimeError(f"{label}: {out.stderr[-2000:]}")
        rows.append(json.loads(line[0][4:]))
        print(f"  {label}: {rows[-1]}", flush=True)
    b = rows[0]
    print("\n| world | frame ms (median) | ratio | client RSS MiB | ratio | server RSS MiB | ratio | MB streamed | ratio |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['world']} | {r['frame_ms']:.0f} | {r['frame_ms'] / b['frame_ms']:.2f} | {r['client_mb']:.0f} | "
              f"{r['client_mb'] / b['client_mb']:.2f} | {r['server_mb']:.0f} | {r['server_mb'] / b['server_mb']:.2f} | "
              f"{r['streamed_mb']:.1f} | {r['streamed_mb'] / max(b['streamed_mb'], 1e-9):.2f} |")
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "scale_sweep.json").write_text(json.dumps(rows, indent=1))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 3.6))
    keys = ("frame_ms", "client_mb", "server_mb", "streamed_mb")
    for k in keys:
        ax.plot([r["world"] for r in rows], [r[k] / b[k] for r in rows], "o-", label=k)
    ax.axhline(1.2, color="grey", ls="--", lw=0.8)
    ax.axhline(0.8, color="grey", ls="--", lw=0.8)
    ax.set_ylabel("ratio to the 0.1 km^2 world")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(OUT / "scale_sweep.png", dpi=90)


if __name__ == "__main__":
    main()
