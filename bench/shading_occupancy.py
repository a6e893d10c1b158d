"""What a lit fragment costs on llvmpipe when the covered texels are scattered, as a crown's leaves are.

llvmpipe shades fragments in SIMD blocks: a block with one covered fragment runs the whole
lighting for all its lanes. This draws one full-screen quad whose texture covers the same share of
the screen five ways, contiguous columns, scattered texels and scattered blocks of 2, 4 and 8 pixels a side, with a
fragment shader that fetches coverage, discards, then runs a fixed amount of arithmetic, and
prints the process CPU time per covered pixel of each (docs/results.md, frame budget).

    .venv/bin/python bench/shading_occupancy.py [--size 512] [--repeat 10]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import moderngl
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from shared.gl.context import create_context  # noqa: E402
from shared.gl.shaders import load_program  # noqa: E402

PATTERNS = ("contiguous", "scattered texels", "scattered 2x2 blocks", "scattered 4x4 blocks", "scattered 8x8 blocks")


def masks(n: int, share: float, rng: np.random.Generator) -> dict:
    """(n, n) coverage masks of one share, one per pattern."""
    contiguous = np.zeros((n, n))
    contiguous[:, :int(round(n * share))] = 1.0
    scattered = (rng.random((n, n)) < share).astype(float)
    blocks = [np.kron(rng.random((n // b, n // b)) < share, np.ones((b, b))) for b in (2, 4, 8)]
    return dict(zip(PATTERNS, (contiguous, scattered, *blocks)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=512, help="target side in pixels")
    ap.add_argument("--repeat", type=int, default=10, help="draws timed per pattern")
    args = ap.parse_args(argv)
    n = args.size
    ctx = create_context(window=False)
    print(f"renderer: {ctx.info['GL_RENDERER']}", flush=True)
    prog = load_program(ctx, "fullscreen.vert", "occupancy.frag")
    vao = ctx.vertex_array(prog, [])
    fbo = ctx.simple_framebuffer((n, n))
    fbo.use()
    rng = np.random.default_rng(0)
    print("| covered share | pattern | CPU ms a draw | ns per covered pixel | vs contiguous |")
    print("|---:|---|---:|---:|---:|")
    for share in (0.5, 0.25, 0.1):
        base = None
        for name, m in masks(n, share, rng).items():
            img = np.zeros((n, n, 4), np.uint8)
            img[..., :3] = 128
            img[..., 3] = (m * 255).astype(np.uint8)
            tex = ctx.texture((n, n), 4, img.tobytes())
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            tex.use(0)
            prog["tex"] = 0
            for _ in range(2):  # warm: the shader's first run compiles its variant
                fbo.clear()
                vao.render(moderngl.TRIANGLES, vertices=3)
                ctx.finish()
            c0 = time.process_time()
            for _ in range(args.repeat):
                fbo.clear()
                vao.render(moderngl.TRIANGLES, vertices=3)
                ctx.finish()
            ms = (time.process_time() - c0) / args.repeat * 1e3
            per = ms * 1e6 / (m.mean() * n * n)
            base = per if base is None else base
            print(f"| {share} | {name} | {ms:.1f} | {per:.0f} | {per / base:.2f}x |", flush=True)
            tex.release()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
