"""Scene pictures of the sun's shadows: each built-in world along its path, low and high sun, without and with.

    .venv/bin/python bench/shadow_pictures.py [--worlds mixed-300,forest-1000,small-forest-300]
        [--views 3] [--size 512x384] [--low 12] [--high 60]

Per world one sheet, docs/img/results/shadows_<world>.png: a row per camera along
the world's path (evenly spaced), columns low sun without | with shadows, high
sun without | with (the sun's azimuth is the path's own). Prints, per picture,
the mean luminance of the frame and the share of pixels the shadows darken by
more than 10 levels; and per world how often the cached map would be drawn again
flying the path in 60 and in 600 frames (its fit moves a snap step or the path's
sun a step; tiles arriving add a few more).
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
from PIL import Image

from client.app import ForestClient
from client.camera_path import CameraPath
from client.local_server import LocalServer
from client.renderer import RenderOptions
from client.shadow_casters import ShadowCasters
from shared.gl.context import create_context, describe
from shared.gl.target import OffscreenTarget
from shared.render.lighting import Light, sun_direction
from shared.render.passes.shadow_map import fit_shadow_map

sys.path.insert(0, str(Path(__file__).resolve().parent))
from table1 import settle  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "docs" / "img" / "results"
LUM = np.array([0.2126, 0.7152, 0.0722])


def redraws(path: CameraPath, world, lod, frames: int, size: int, snap_texels: int) -> int:
    """Times the shadow map's fit changes along ``path`` flown in ``frames`` frames."""
    radius = ShadowCasters.radius_of(lod, world)
    keys = []
    for i in range(frames):
        t = i / max(frames - 1, 1)
        sun = path.sun(t)
        keys.append(fit_shadow_map(path.camera(world, t).position, Light().sun_dir if sun is None else sun,
                                   radius, size, snap_texels).key)
    return 1 + sum(a != b for a, b in zip(keys, keys[1:]))


def sun_azimuth(path: CameraPath, t: float) -> float:
    s = path.sun(t)
    if s is None:
        return 35.0
    return float(np.degrees(np.arctan2(s[2], s[0])))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--worlds", default="mixed-300,forest-1000,small-forest-300")
    ap.add_argument("--views", type=int, default=3)
    ap.add_argument("--size", default="512x384")
    ap.add_argument("--low", type=float, default=12.0, help="low sun elevation, degrees")
    ap.add_argument("--high", type=float, default=60.0, help="high sun elevation, degrees")
    ap.add_argument("--cache", default=None, help="server cache folder (default: the user cache)")
    args = ap.parse_args()
    w, h = (int(v) for v in args.size.split("x"))
    ctx = create_context(window=False)
    print(f"command: {' '.join(sys.argv)}\nmachine: {describe(ctx)}\n")
    print("| world | view | sun elevation | mean luminance without / with | pixels darkened > 10 levels |")
    print("|---|---:|---:|---:|---:|")
    OUT.mkdir(parents=True, exist_ok=True)
    target = OffscreenTarget(ctx, (w, h), samples=0)
    with LocalServer(Path("/tmp/cloudforest-shadow-pictures-server.log"), cache=args.cache, workers=1) as server:
        for name in args.worlds.split(","):
            client = ForestClient(server.url, ctx, world=name)
            client.wait_ready(timeout=900)
            path = CameraPath.load(name)
            rows = []
            for v in range(args.views):
                t = (v + 0.5) / args.views
                cam = path.camera(client.scene.world, t)
                settle(client, cam, (w, h), path.far)
                focal = h / (2 * np.tan(np.radians(cam.fov) / 2))
                row = []
                for elevation in (args.low, args.high):
                    light = replace(Light(), sun_dir=sun_direction(sun_azimuth(path, t), elevation))
                    pics = []
                    for shadows in (False, True):
                        target.use(clear=(0, 0, 0, 1))
                        client.render(cam, light, w / h, RenderOptions(shadows=shadows), focal)
                        pics.append(target.read()[..., :3])
                    off, on = (p.astype(np.float64) for p in pics)
                    darker = float(((off - on) @ LUM > 10).mean())
                    print(f"| {name} | {v} | {elevation:g} | {(off @ LUM).mean():.1f} / {(on @ LUM).mean():.1f} | "
                          f"{100 * darker:.1f}% |", flush=True)
                    row += pics
                rows.append(np.hstack(row))
            sm = client.renderer.shadow_map
            counts = [redraws(path, client.scene.world, client.scene.lod, n, sm.size, sm.snap_texels) for n in (60, 600)]
            client.close()
            print(f"{name}: the map is drawn {counts[0]} times in 60 frames of the path, {counts[1]} in 600")
            out = OUT / f"shadows_{name}.png"
            Image.fromarray(np.vstack(rows)).save(out, optimize=True)
            print(f"wrote {out}")
    target.release()


if __name__ == "__main__":
    main()
