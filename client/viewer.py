"""The windowed viewer (glfw): fly camera, ring and lighting toggles, a statistics line.

Keys: W/A/S/D/Q/E move, mouse (left button held) looks, Shift faster,
+/- speed, arrows turn the sun, 1-6 toggle near/band/middle/far/horizon/terrain,
L cycles lighting (normal texture, pre-lit, colour only), C colours by LOD
class, Esc quits.
"""
from __future__ import annotations

import time

import moderngl
import numpy as np
from PIL import Image, ImageDraw

from shared.render.camera import Camera
from shared.render.lighting import Light, sun_direction
from shared.gl.upload import set_uniforms
from shared.gl.shaders import load_program

from .app import ForestClient
from .camera_path import CameraPath
from .renderer import RenderOptions

RINGS = ("near", "band", "middle", "far", "horizon", "terrain")
MODES = ("normal", "prelit", "color")


class Overlay:
    """Text drawn with Pillow into a texture, shown in the top-left corner."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.prog = load_program(ctx, "overlay.vert", "overlay.frag")
        quad = np.array([0, 0, 1, 0, 1, 1, 0, 0, 1, 1, 0, 1], "f4")
        self.vbo = ctx.buffer(quad.tobytes())
        self.vao = ctx.vertex_array(self.prog, [(self.vbo, "2f", "in_position")])
        self.tex = None
        self.size = (0, 0)

    def set_text(self, lines: list[str]) -> None:
        """Render ``lines`` into the overlay texture (replaces the previous text)."""
        w, h = 8 * max(len(s) for s in lines) + 12, 14 * len(lines) + 8
        img = Image.new("RGBA", (w, h), (0, 0, 0, 150))
        d = ImageDraw.Draw(img)
        for i, s in enumerate(lines):
            d.text((6, 4 + 14 * i), s, fill=(255, 255, 255, 255))
        if self.tex is not None:
            self.tex.release()
        self.tex = self.ctx.texture((w, h), 4, np.asarray(img)[::-1].tobytes())
        self.size = (w, h)

    def draw(self, screen: tuple[int, int]) -> None:
        """Blend the overlay into the top-left corner of a ``screen`` (w, h) pixels."""
        if self.tex is None:
            return
        self.ctx.disable(moderngl.DEPTH_TEST)
        self.ctx.enable(moderngl.BLEND)
        self.ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        self.tex.use(0)
        set_uniforms(self.prog, {"texture0": 0, "rect": (8.0, 8.0, *map(float, self.size)), "screen": tuple(map(float, screen))})
        self.vao.render(moderngl.TRIANGLES)
        self.ctx.disable(moderngl.BLEND)


def run_window(url: str, world: str | None, size: tuple[int, int], options: RenderOptions, cache_dir=None) -> int:
    """The interactive glfw viewer: fly camera, toggles and a statistics overlay; returns an exit code."""
    import glfw

    if not glfw.init():
        raise RuntimeError("glfw could not initialise a display; use --headless")
    glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
    glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
    glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
    glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
    glfw.window_hint(glfw.SAMPLES, 4)
    win = glfw.create_window(size[0], size[1], "cloudforest", None, None)
    if not win:
        glfw.terminate()
        raise RuntimeError("could not open a window; use --headless")
    glfw.make_context_current(win)
    glfw.swap_interval(0)
    ctx = moderngl.create_context()
    client = ForestClient(url, ctx, world=world, cache_dir=cache_dir, surfaces=options.surfaces)
    overlay = Overlay(ctx)
    try:
        client.wait_ready()
        start = CameraPath.load(client.scene.world.name if client.scene.world.name in
                                ("mixed-300", "forest-1000", "small-forest-300", "endless") else "mixed-300")
        cam0 = start.camera(client.scene.world, 0.0)
        pos = np.array(cam0.position)
        f = cam0.forward
        yaw, pitch = np.arctan2(f[2], f[0]), np.arcsin(np.clip(f[1], -1, 1))
        speed, sun_az, sun_el = 5.0, 35.0, 50.0
        last = time.perf_counter()
        mouse = None
        frame_ms, stats, text_at = 0.0, None, 0.0

        def on_key(w, key, sc, action, mods):
            nonlocal speed
            if action != glfw.PRESS:
                return
            if key == glfw.KEY_ESCAPE:
                glfw.set_window_should_close(w, True)
            elif glfw.KEY_1 <= key <= glfw.KEY_6:
                ring = RINGS[key - glfw.KEY_1]
                setattr(options, ring, not getattr(options, ring))
            elif key == glfw.KEY_L:
                options.lighting = MODES[(MODES.index(options.lighting) + 1) % len(MODES)]
            elif key == glfw.KEY_C:
                options.debug_lod = not options.debug_lod
            elif key in (glfw.KEY_EQUAL, glfw.KEY_KP_ADD):
                speed *= 2
            elif key in (glfw.KEY_MINUS, glfw.KEY_KP_SUBTRACT):
                speed /= 2

        glfw.set_key_callback(win, on_key)
        while not glfw.window_should_close(win):
            glfw.poll_events()
            now = time.perf_counter()
            dt, last = now - last, now
            if glfw.get_mouse_button(win, glfw.MOUSE_BUTTON_LEFT) == glfw.PRESS:
                x, y = glfw.get_cursor_pos(win)
                if mouse is not None:
                    yaw += (x - mouse[0]) * 0.004
                    pitch = float(np.clip(pitch - (y - mouse[1]) * 0.004, -1.5, 1.5))
                mouse = (x, y)
            else:
                mouse = None
            fwd = np.array([np.cos(pitch) * np.cos(yaw), np.sin(pitch), np.cos(pitch) * np.sin(yaw)])
            right = np.cross(fwd, [0, 1, 0])
            right /= np.linalg.norm(right)
            v = speed * dt * (4 if glfw.get_key(win, glfw.KEY_LEFT_SHIFT) == glfw.PRESS else 1)
            keys = {glfw.KEY_W: fwd, glfw.KEY_S: -fwd, glfw.KEY_D: right, glfw.KEY_A: -right,
                    glfw.KEY_E: np.array([0, 1.0, 0]), glfw.KEY_Q: np.array([0, -1.0, 0])}
            for k, d in keys.items():
                if glfw.get_key(win, k) == glfw.PRESS:
                    pos = pos + d * v
            for k, (da, de) in {glfw.KEY_LEFT: (-40, 0), glfw.KEY_RIGHT: (40, 0), glfw.KEY_UP: (0, 20),
                                glfw.KEY_DOWN: (0, -20)}.items():
                if glfw.get_key(win, k) == glfw.PRESS:
                    sun_az += da * dt
                    sun_el = float(np.clip(sun_el + de * dt, 2, 89))
            w, h = glfw.get_framebuffer_size(win)
            cam = Camera(position=pos, target=pos + fwd, fov=60.0, near=0.2, far=start.far)
            client.update(cam, (w, h), start.far)
            ctx.screen.use()
            ctx.viewport = (0, 0, w, h)
            ctx.clear(0, 0, 0, 1, depth=1.0)
            t0 = time.perf_counter()
            stats = client.render(cam, Light(sun_dir=sun_direction(sun_az, sun_el)), w / max(h, 1), options,
                                  h / (2 * np.tan(np.radians(30))))
            frame_ms = 0.9 * frame_ms + 0.1 * (time.perf_counter() - t0) * 1e3
            if now > text_at:
                text_at = now + 0.5
                p = stats.plants
                overlay.set_text([
                    f"{1000 / max(frame_ms, 1e-3):5.1f} fps  {frame_ms:6.1f} ms  {stats.draw_calls} draws  "
                    f"{stats.triangles / 1e6:.2f} M tris",
                    f"plants near {p['near']} band {p['band']} middle {p['middle']}  tiles far {stats.tiles['far']} "
                    f"horizon {stats.tiles['horizon']}  {client.stream.bytes_received / 1e6:.1f} MB",
                    "rings " + " ".join(f"{i + 1}:{r}{'+' if getattr(options, r) else '-'}" for i, r in enumerate(RINGS))
                    + f"  L:{options.lighting}  C:lod colours{'+' if options.debug_lod else '-'}"])
            overlay.draw((w, h))
            glfw.swap_buffers(win)
    finally:
        client.close()
        glfw.terminate()
    return 0
