"""Offscreen render target with multisampling, read back as an image."""
from __future__ import annotations

import moderngl
import numpy as np


class OffscreenTarget:
    """A multisampled colour + depth framebuffer and a single-sample copy to read from."""

    def __init__(self, ctx: moderngl.Context, size: tuple[int, int], samples: int = 4):
        w, h = int(size[0]), int(size[1])
        if not (1 <= w <= 16384 and 1 <= h <= 16384):
            raise ValueError(f"target size {size!r} must be within 1..16384")
        self.ctx = ctx
        self.size = (w, h)
        self.samples = min(samples, ctx.max_samples) if samples > 1 else 0
        self._color = ctx.renderbuffer((w, h), 4, samples=self.samples)
        self._depth = ctx.depth_renderbuffer((w, h), samples=self.samples)
        self.fbo = ctx.framebuffer([self._color], self._depth)
        if self.samples:
            self._resolved = ctx.renderbuffer((w, h), 4)
            self._resolve_fbo = ctx.framebuffer([self._resolved])
        else:
            self._resolved, self._resolve_fbo = None, self.fbo

    def use(self, clear=(0.0, 0.0, 0.0, 0.0)) -> None:
        self.fbo.use()
        self.ctx.viewport = (0, 0, *self.size)
        if clear is not None:
            self.fbo.clear(*clear, depth=1.0)

    def read(self) -> np.ndarray:
        """(H, W, 4) uint8, row 0 at the top of the picture."""
        if self.samples:
            self.ctx.copy_framebuffer(self._resolve_fbo, self.fbo)
        data = self._resolve_fbo.read(components=4, alignment=1)
        img = np.frombuffer(data, dtype=np.uint8).reshape(self.size[1], self.size[0], 4)
        return img[::-1].copy()

    def release(self) -> None:
        if self.fbo is None:
            return
        extra = (self._resolve_fbo, self._resolved) if self.samples else ()
        for obj in (self.fbo, self._color, self._depth, *extra):
            obj.release()
        self.fbo = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()
