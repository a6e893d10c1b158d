"""What a discarded fragment costs on this GL: does a discard save the shader's work after it?

A full-screen quad with a fragment shader of eight texture fetches (the "body"), drawn in five
ways, on a cleared target (every fragment passes the depth test) and behind a nearer depth (every
fragment fails it). Prints ns per pixel, wall and process CPU (llvmpipe's threads included), and
each one's ratio to the body alone:

- body: no discard;
- discard, then body: every fragment discarded before the fetches;
- one fetch, discard, then body: coverage first, as billboard.frag does;
- return, then body: the work after a return that every lane takes;
- body in a loop after the discard: eight iterations, each one fetch.

On Mesa llvmpipe (the NIR path) a discard only clears the lanes' mask: the code after it runs for
them anyway, so "discard, then body" costs what the body does; the loop's back edge tests the mask,
so the loop stops after one iteration. A fragment that fails the depth test is rejected before the
shader runs (about 2 ns), discard or not. So on this rasteriser a card's transparent texels cost
what its opaque ones do unless something nearer was drawn first.

    .venv/bin/python bench/discard_cost.py [--size 1024x768] [--repeat 10]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import moderngl
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from shared.gl.context import create_context, describe  # noqa: E402

VERTEX = """#version 330 core
in vec2 in_pos;
out vec2 v_uv;
void main() { gl_Position = vec4(in_pos, 0.0, 1.0); v_uv = in_pos * 0.5 + 0.5; }
"""
BODY = """    vec4 s = texture(tex0, v_uv) + texture(tex0, v_uv * 1.1) + texture(tex0, v_uv * 1.2)
           + texture(tex0, v_uv * 1.3) + texture(tex0, v_uv * 1.4) + texture(tex0, v_uv * 1.5)
           + texture(tex0, v_uv * 1.6) + texture(tex0, v_uv * 1.7);
    f = s * 0.125;
"""
LOOP = """    vec4 s = vec4(0.0);
    for (int i = 0; i < 8; i++) s += texture(tex0, v_uv * (1.0 + 0.1 * float(i)));
    f = s * 0.125;
"""
# KILL is true at run time for every fragment, but not to the compiler (a uniform)
VARIANTS = {
    "body": BODY,
    "discard, then body": "    if (kill) discard;\n" + BODY,
    "one fetch, discard, then body": "    if (texture(tex0, v_uv * 0.9).a > -1.0 && kill) discard;\n" + BODY,
    "return, then body": "    if (kill) { f = vec4(0.0); return; }\n" + BODY,
    "body in a loop after the discard": "    if (kill) discard;\n" + LOOP,
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", default="1024x768")
    ap.add_argument("--repeat", type=int, default=10)
    args = ap.parse_args(argv)
    w, h = (int(v) for v in args.size.lower().split("x"))
    ctx = create_context(window=False)
    print(f"command: {' '.join(sys.argv)}\nGL: {describe(ctx)}\n", flush=True)
    fbo = ctx.framebuffer([ctx.renderbuffer((w, h), 4)], ctx.depth_renderbuffer((w, h)))
    fbo.use()
    texels = np.random.default_rng(0).integers(0, 255, (512, 512, 4), dtype=np.uint8)
    tex = ctx.texture((512, 512), 4, texels.tobytes())
    tex.build_mipmaps()
    tex.use(0)
    quad = ctx.buffer(np.array([-1, -1, 1, -1, -1, 1, 1, 1], "f4").tobytes())
    ctx.enable(moderngl.DEPTH_TEST)
    ctx.depth_func = "<"
    rows = []
    # what every timing below includes: the colour and depth clear before each draw
    t0 = time.perf_counter()
    for _ in range(args.repeat):
        fbo.clear(depth=1.0)
    ctx.finish()
    clear_ns = (time.perf_counter() - t0) / (args.repeat * w * h) * 1e9
    for depth, where in ((1.0, "passes the depth test"), (0.2, "fails the depth test")):
        for name, body in VARIANTS.items():
            fs = ("#version 330 core\nuniform sampler2D tex0;\nuniform bool kill;\nin vec2 v_uv;\nout vec4 f;\n"
                  "void main() {\n" + body + "}\n")
            prog = ctx.program(vertex_shader=VERTEX, fragment_shader=fs)
            prog["tex0"].value = 0
            if "kill" in prog:
                prog["kill"].value = name != "body"
            vao = ctx.vertex_array(prog, [(quad, "2f", "in_pos")])
            fbo.clear(depth=depth)
            vao.render(moderngl.TRIANGLE_STRIP)   # compiles the variant
            ctx.finish()
            t0, c0 = time.perf_counter(), time.process_time()
            for _ in range(args.repeat):
                fbo.clear(depth=depth)
                vao.render(moderngl.TRIANGLE_STRIP)
            ctx.finish()
            n = args.repeat * w * h
            rows.append((where, name, (time.perf_counter() - t0) / n * 1e9, (time.process_time() - c0) / n * 1e9))
            print(f"  {where}: {name} ...", flush=True)
            vao.release()
            prog.release()
    print(f"\nEach timing includes a clear, {clear_ns:.1f} ns a pixel (wall) alone.")
    print(f"\n| fragment | shader | ns / px wall | ns / px CPU | CPU / body's |\n|---|---|---:|---:|---:|")
    body_cpu = {where: cpu for where, name, _, cpu in rows if name == "body"}
    for where, name, wall, cpu in rows:
        print(f"| {where} | {name} | {wall:.1f} | {cpu:.1f} | {cpu / body_cpu[where]:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
