"""The paper's Fig. 4: the six crossfade states of one plant, drawn by the client renderer.

    .venv/bin/python bench/crossfade_figure.py [--species oak]

Top row: billboards alone and geometry alone at each state; bottom row: both,
as the viewer draws a plant in the band. Writes docs/img/results/crossfade.png.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image

from client.renderer import ForestRenderer, RenderOptions
from client.scene import Frame
from server.bake.cloud_baker import build_cloud
from shared.render.camera import frame_bounds
from shared.render.crossfade import N_STATES, alpha_threshold, keep_fraction
from shared.plant.generator import generate
from shared.gl.context import create_context
from shared.render.lighting import Light
from shared.gl.target import OffscreenTarget

OUT = Path(__file__).resolve().parents[1] / "docs" / "img" / "results"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--species", default="oak")
    ap.add_argument("--size", type=int, default=256)
    args = ap.parse_args()
    ctx = create_context(window=False)
    model = generate(args.species, detail=0.35)
    cloud = build_cloud(model, ctx=ctx, n_billboards=64)
    r = ForestRenderer(ctx)
    r.set_species([model], [[cloud]], [cloud])
    cam = frame_bounds(model.bounds(), (-0.8, -0.15, -0.6), fov=35)
    opt = RenderOptions(terrain=False, far=False, horizon=False, fog_density=0.0)
    row = np.array([[0, 0, 0, 1.0, 1.0, 0.0, 0.0]], np.float32)
    panels = {"billboards": [], "geometry": [], "both": []}
    with OffscreenTarget(ctx, (args.size, args.size), samples=4) as t:
        for state in range(N_STATES):
            g = row.copy(); g[0, 6] = keep_fraction(state)
            b = row.copy(); b[0, 6] = alpha_threshold(state)
            for name, frame in (("billboards", Frame([None], [[b if state else None]])),
                                ("geometry", Frame([g if state < 5 else None], [[None]])),
                                ("both", Frame([g if state < 5 else None], [[b if state else None]]))):
                t.use(clear=(0, 0, 0, 1))
                r.draw(frame, cam, Light(), 1.0, opt)
                panels[name].append(t.read()[..., :3])
    sheet = np.vstack([np.hstack(panels["billboards"]), np.hstack(panels["geometry"]), np.hstack(panels["both"])])
    OUT.mkdir(parents=True, exist_ok=True)
    Image.fromarray(sheet).save(OUT / "crossfade.png", optimize=True)
    print(f"states 0..5: alpha thresholds {list(alpha_threshold(np.arange(N_STATES)))}, "
          f"leaves kept {[round(float(k), 1) for k in keep_fraction(np.arange(N_STATES))]}; wrote {OUT / 'crossfade.png'}")
    r.close()


if __name__ == "__main__":
    main()
