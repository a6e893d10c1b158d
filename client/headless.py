"""Headless fly-through: a camera path rendered offscreen (EGL) to PNGs and a CSV of statistics."""
from __future__ import annotations

import csv
import json
import platform
import resource
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from shared.gl.context import describe
from shared.render.lighting import Light
from shared.gl.target import OffscreenTarget

from .app import ForestClient
from .camera_path import CameraPath
from .renderer import RenderOptions

FIELDS = ("frame", "t", "frame_ms", "update_ms", "wait_s", "draw_calls", "triangles", "near", "band", "middle",
          "far_tiles", "horizon_tiles", "terrain_tiles", "bytes_received", "scene_mb", "rss_mb")


def rss_mb() -> float:
    """This process's resident memory in MiB (Linux /proc), 0 elsewhere."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def fly(client: ForestClient, path: CameraPath, frames: int, size: tuple[int, int], out: Path,
        options: RenderOptions | None = None, light: Light | None = None, wait: float = 120.0,
        save_every: int = 1, progress: bool = True, samples: int = 4) -> dict:
    """Fly ``path`` in ``frames`` steps; before each frame wait (up to ``wait`` s) until every
    tile the server selected for this camera is on hand, so pictures are repeatable."""
    out.mkdir(parents=True, exist_ok=True)
    options = options or RenderOptions()
    fixed_light = light is not None  # a caller's light wins over the path's sun
    light = light or Light()
    w, h = size
    aspect = w / h
    rows = []
    target = OffscreenTarget(client.ctx, size, samples=samples)
    world = client.scene.world
    bar = tqdm(range(frames), desc="frames", unit="frame", disable=not progress)
    # PNG encoding (about 0.4 s a frame at 1024x768) runs beside the render loop, outside the frame time.
    writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="png")
    pending = []
    for i in bar:
        t = i / max(frames - 1, 1)
        cam = path.camera(world, t)
        sun = path.sun(t) if not fixed_light else None
        if sun is not None:  # the path's own sun: low over the canopy, high in the clearing, ...
            light = replace(light, sun_dir=sun)
        focal = h / (2 * np.tan(np.radians(cam.fov) / 2))
        t0 = time.perf_counter()
        client.update(cam, (w, h), path.far)
        deadline = time.time() + wait
        while not client.complete() and time.time() < deadline:
            time.sleep(0.02)
            client.update(cam, (w, h), path.far)
        wait_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        client.update(cam, (w, h), path.far)
        update_ms = (time.perf_counter() - t1) * 1e3
        target.use(clear=(0, 0, 0, 1))
        t2 = time.perf_counter()
        stats = client.render(cam, light, aspect, options, focal)
        client.ctx.finish()
        frame_ms = (time.perf_counter() - t2) * 1e3
        if save_every and i % save_every == 0:
            pixels = target.read()[..., :3]
            pending.append(writer.submit(lambda a, f: Image.fromarray(a).save(f), pixels, out / f"frame_{i:04d}.png"))
        rows.append({"frame": i, "t": round(t, 4), "frame_ms": round(frame_ms, 2), "update_ms": round(update_ms, 2),
                     "wait_s": round(wait_s, 2), "draw_calls": stats.draw_calls, "triangles": stats.triangles,
                     **stats.plants, "far_tiles": stats.tiles["far"], "horizon_tiles": stats.tiles["horizon"],
                     "terrain_tiles": stats.tiles["terrain"], "bytes_received": client.stream.bytes_received,
                     "scene_mb": round(client.scene.bytes / 2**20, 1), "rss_mb": round(rss_mb(), 1)})
        bar.set_postfix(ms=f"{frame_ms:.0f}", calls=stats.draw_calls)
    target.release()
    writer.shutdown(wait=True)
    for job in pending:
        job.result()  # a failed write (disk full, say) is an error, not a missing picture
    with open(out / "stats.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, FIELDS)
        wr.writeheader()
        wr.writerows(rows)
    ft = np.array([r["frame_ms"] for r in rows])
    summary = {
        "world": world.name, "frames": frames, "size": list(size), "samples": target.samples,
        "renderer": describe(client.ctx),
        "machine": platform.processor() or platform.machine(),
        "frame_ms": {"min": float(ft.min()), "median": float(np.median(ft)), "max": float(ft.max())},
        "fps_median": float(1000.0 / np.median(ft)),
        "draw_calls_mean": float(np.mean([r["draw_calls"] for r in rows])),
        "triangles_mean": float(np.mean([r["triangles"] for r in rows])),
        "plants_mean": {k: float(np.mean([r[k] for r in rows])) for k in ("near", "band", "middle")},
        "bytes_received": client.stream.bytes_received, "tile_bytes": client.tile_bytes,
        "asset_bytes_downloaded": client.assets.downloaded,
        "errors": client.errors[:10],
    }
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
