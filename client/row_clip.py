"""The last frame's depth: clip lines below which each plant and slice tile is hidden, and tiles hidden whole.

After a frame the renderer reads the bound framebuffer's depth (through a single-sample copy
when it is multisampled) and keeps the farthest depth of each cell of ``fine`` x ``fine``
pixels. For the next frame those cells are seen from its camera: as they are when the camera
has not moved, reprojected when it moved or turned a little (each cell's farthest point moved
into the new view; what the move uncovers hides nothing), and not at all (nothing clipped) past
``max_move`` metres or ``max_turn_deg`` degrees, or when the size or the lens changed: then
the frame is drawn whole and its depth serves the next. Pooled into cells of ``fine * pool``
pixels, they give each cloud instance and horizon tile its clip line, and say which far
and middle-ring tiles are hidden whole (:mod:`shared.render.hidden_rows`).

This is the renderer's only occlusion test, and it costs no fragments. GL occlusion queries
on tile boxes did the same job before, and cost more than they saved on every built-in path:
conditional rendering waits on each query, so llvmpipe finished the frame so far before every
far and horizon tile, and the boxes rasterised 5 to 6 fragments a pixel (docs/results.md,
"One occlusion test").
"""
from __future__ import annotations

import moderngl
import numpy as np

from shared.render.hidden_rows import (NO_CLIP, column_max_table, depth_cells, hidden_below, instance_bounds,
                                       reproject_cells)
from shared.render.passes.instances import CARD_CLIPS

# What the renderer keeps from the last frame is used only while the camera stays this near
# where it was (past it, a reprojection uncovers too much to hide anything)
MAX_MOVE = 2.0        # metres
MAX_TURN_DEG = 4.0


def camera_stayed(then, position, forward, max_move: float = MAX_MOVE, min_cos: float | None = None) -> bool:
    """Whether a camera at ``position`` looking along ``forward`` is within ``max_move`` metres and
    an angle of cosine ``min_cos`` (default: MAX_TURN_DEG) of ``then``, a (position, forward) pair or None."""
    if then is None:
        return False
    min_cos = float(np.cos(np.radians(MAX_TURN_DEG))) if min_cos is None else min_cos
    return bool(np.linalg.norm(np.asarray(position, np.float64) - then[0]) <= max_move
                and float(np.dot(forward, then[1])) >= min_cos)


# the 8 corners of a box as (lo, hi) choices per axis
_CORNERS = np.array([[(b >> a) & 1 for a in range(3)] for b in range(8)], bool)
_IDENTITY = np.array([[0.0, 0.0, 0.0, 1.0, 1.0, 0.0]])   # an instance row that leaves a cloud where it is


class RowClipper:
    """Depth cells of the last frame; owns the single-sample copy it reads multisampled targets through."""

    def __init__(self, ctx: moderngl.Context, fine: int = 4, pool: int = 2, margin_px: float = 2.0,
                 max_move: float = MAX_MOVE, max_turn_deg: float = MAX_TURN_DEG, min_px: float = 48.0,
                 min_gain: float = 1.0, backoff: int = 8):
        self.ctx = ctx
        # plants whose reach on screen is under this many pixels are drawn unclipped: working out
        # their lines cost more than their fragments (mixed-300's ferns: 15 ms a frame at 16 px)
        self.min_px = float(min_px)
        # a frame whose lines cut less than ``min_gain`` rectangle pixels per screen pixel reads no
        # depth for the next ``backoff`` frames (the readback is 4 to 5 ms at 1024 x 768)
        self.min_gain, self.backoff = float(min_gain), int(backoff)
        self.cut_px = 0.0        # rectangle pixels this frame's lines and hidden objects left out
        self._skip = 0
        self._unreadable = False
        self.fine, self.pool, self.margin_px = int(fine), int(pool), float(margin_px)
        self.cell = self.fine * self.pool
        self.max_move, self.min_cos = float(max_move), float(np.cos(np.radians(max_turn_deg)))
        self._last = None        # (cells, view_proj, proj, (eye, forward), size) of the last frame read
        self._table = None       # this frame's column_max_table, or None: clip nothing
        self._view = self._proj = self._vp = None
        self._copy = None        # (framebuffer, depth renderbuffer, colour renderbuffers): single-sample, for multisampled targets

    def begin(self, view: np.ndarray, proj: np.ndarray, eye, forward, size) -> bool:
        """Make this frame's cells from the last frame's; False when there are none to use."""
        self._view, self._proj = np.asarray(view, np.float64), np.asarray(proj, np.float64)
        vp = self._vp = self._proj @ self._view
        self._table = None
        self.cut_px = 0.0
        if self._last is None:
            return False
        cells, vp0, proj0, then, size0 = self._last
        eye = np.asarray(eye, np.float64)
        if (tuple(size) != size0 or not np.allclose(proj0, self._proj, rtol=1e-6, atol=1e-9)
                or not camera_stayed(then, eye, forward, self.max_move, self.min_cos)):
            return False
        if not np.allclose(vp, vp0, rtol=1e-7, atol=1e-9):
            cells = reproject_cells(cells, vp0, vp)
        self._table = column_max_table(depth_cells(cells, self.pool))
        self._height, self._size = size0[1], size0
        self._eye = eye
        self._focal = abs(self._proj[1, 1]) * size0[1] / 2   # pixels per metre at 1 m (perspective)
        return True

    @property
    def active(self) -> bool:
        """Whether this frame clips anything."""
        return self._table is not None

    def instances(self, gpu, rows: np.ndarray) -> np.ndarray:
        """(N, 7) instance rows of cloud ``gpu`` -> (M, 24): the wholly hidden left out, each with its
        clip line, or for a cloud of at most 16 billboards each billboard's."""
        rows = np.asarray(rows, np.float32)
        cards = gpu.card_corners
        by_card = cards is not None and len(cards) <= CARD_CLIPS   # as billboard.vert's card_clips
        if self._table is None or len(rows) == 0 or (not by_card and gpu.hull is None):
            return rows
        reach = float(np.abs(gpu.bounds).max(axis=0) @ np.abs(gpu.bounds).max(axis=0)) ** 0.5
        dist = np.linalg.norm(rows[:, :3] - self._eye, axis=1)
        big = np.flatnonzero(reach * rows[:, 3] * self._focal >= self.min_px * np.maximum(dist, 1e-3))
        lines = np.full((len(rows), 1 + CARD_CLIPS), NO_CLIP, np.float32)
        keep = np.ones(len(rows), bool)
        if len(big):
            sub = rows[big]
            if by_card:
                # each billboard by its rectangle, all in one call; a plant is hidden when all are
                k = len(cards)
                ext, near = instance_bounds(cards.reshape(-1, 3), sub, self._vp, group=4)
                c, h = hidden_below(self._table, ext.reshape(-1, 4), near.ravel(), self.margin_px, self.cell,
                                    self._height)
                lines[big, 1:1 + k] = c.reshape(-1, k)
                hidden = h.reshape(-1, k).all(axis=1)
                self._count_cut(ext.reshape(-1, 4), c, h)
            else:
                ext, near = instance_bounds(gpu.hull, sub, self._vp)
                c, hidden = hidden_below(self._table, ext, near, self.margin_px, self.cell, self._height)
                lines[big, 0] = c
                self._count_cut(ext, c, hidden)
            keep[big] = ~hidden
        return np.hstack([rows, lines])[keep]

    def _count_cut(self, extent: np.ndarray, clip: np.ndarray, hidden: np.ndarray) -> None:
        x0, x1, y0, y1 = (np.clip(v, -1.0, 1.0) for v in extent.T)
        top = np.where(hidden, y1, np.clip(clip, -1.0, 1.0))
        w, h = self._size
        # fmax: an object through the eye's plane has NaN corners and cut nothing
        self.cut_px += float(np.sum(np.fmax(x1 - x0, 0) * np.fmax(top - y0, 0))) * w * h / 4

    def boxes(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """(N, 3) low and high corners of world boxes -> (N,) bool: wholly hidden behind the last
        frame's depth (all False when this frame has none to use). A box through the eye's plane
        or off the screen is not hidden."""
        lo, hi = np.asarray(lo, np.float32).reshape(-1, 3), np.asarray(hi, np.float32).reshape(-1, 3)
        if lo.shape != hi.shape:
            raise ValueError(f"box corners lo {lo.shape} and hi {hi.shape} must match")
        n = len(lo)
        if self._table is None or n == 0:
            return np.zeros(n, bool)
        corners = np.where(_CORNERS[None], hi[:, None], lo[:, None])
        ext, near = instance_bounds(corners.reshape(-1, 3), _IDENTITY, self._vp, group=8)
        _, hidden = hidden_below(self._table, ext[0], near[0], self.margin_px, self.cell, self._height)
        self._count_cut(ext[0], np.full(n, NO_CLIP), hidden)
        return hidden

    def tiles(self, gpus: list) -> tuple[list, np.ndarray]:
        """Clouds drawn in world space (horizon tiles): ([(K,) clip line of each billboard], wholly
        hidden (N,)); a tile is hidden when all its billboards are."""
        n = len(gpus)
        if self._table is None or n == 0:
            return [None] * n, np.zeros(n, bool)
        cards = [g.card_corners if g.card_corners is not None else np.full((1, 4, 3), np.nan) for g in gpus]
        counts = np.array([len(c) for c in cards])
        ext, near = instance_bounds(np.concatenate(cards).reshape(-1, 3), _IDENTITY, self._vp, group=4)
        clip, hidden = hidden_below(self._table, ext[0], near[0], self.margin_px, self.cell, self._height)
        self._count_cut(ext[0], clip, hidden)
        edges = np.concatenate([[0], np.cumsum(counts)])
        lines = [clip[a:b] for a, b in zip(edges[:-1], edges[1:])]
        whole = np.array([bool(hidden[a:b].all()) for a, b in zip(edges[:-1], edges[1:])])
        return lines, whole

    def end(self, camera_eye, camera_forward) -> None:
        """Read the finished frame's depth from the bound framebuffer for the next frame (unless the
        last lines cut too little: then none for ``backoff`` frames)."""
        fbo = self.ctx.fbo
        size = tuple(fbo.size)
        if self._skip > 0:
            self._skip -= 1
            self._last = None
            return
        if self._table is not None and self.cut_px < self.min_gain * size[0] * size[1]:
            self._skip = self.backoff
            self._last = None
            return
        if self._unreadable:
            return
        if fbo.glo != 0 and fbo.depth_attachment is None:
            # a target without a depth buffer (GL reads it as zeros: everything would look hidden);
            # a window's default framebuffer has one (glfw's default 24 bits)
            self._last, self._unreadable = None, True
            return
        src = fbo
        try:
            if fbo.samples:
                if self._copy is None or self._copy[1].size != size:
                    self._release_copy()
                    # moderngl blits colour with depth, so the copy has colour attachments like the
                    # source's (a window's default framebuffer lists none: it has one)
                    depth = self.ctx.depth_renderbuffer(size)
                    colors = [self.ctx.renderbuffer(size, 4) for _ in (fbo.color_attachments or [None])]
                    self._copy = (self.ctx.framebuffer(colors, depth), depth, *colors)
                self.ctx.copy_framebuffer(self._copy[0], fbo)
                src = self._copy[0]
            raw = src.read(viewport=(0, 0, *size), components=1, attachment=-1, dtype="f4")
        except moderngl.Error:
            # a framebuffer without a depth buffer to read (or copy): draw everything whole from now on
            self._last, self._unreadable = None, True
            return
        finally:
            if src is not fbo:
                fbo.use()
        depth = np.frombuffer(raw, np.float32).reshape(size[1], size[0])
        self._last = (depth_cells(depth, self.fine), self._vp, self._proj,
                      (np.asarray(camera_eye, np.float64), np.asarray(camera_forward, np.float64)), size)

    def forget(self) -> None:
        """Drop the last frame's depth and this frame's cells (and any backoff, or a target found
        unreadable): nothing is clipped until a frame is read again."""
        self._last = self._table = None
        self._skip = 0
        self._unreadable = False

    def _release_copy(self) -> None:
        if self._copy is not None:
            for obj in self._copy:
                obj.release()
            self._copy = None

    def release(self) -> None:
        """Release the single-sample copy."""
        self._release_copy()
        self._last = None
