"""Occlusion culling: skip tiles the depth buffer already hides.

Two uses of GL occlusion queries on a tile's bounding box (depth test on,
nothing written):

- far and horizon tiles, in this frame: each tile's box is tested against what
  the nearer passes drew (the renderer draws front to back), and the tile is
  drawn under conditional rendering, so a hidden tile costs its box only;
- middle-ring instance tiles, from the previous frame: after the frame, their
  boxes are tested against the finished depth buffer; a tile that showed no
  sample is left out of the next frame's instance rows, unless the camera has
  moved or turned more than a little since (then everything is drawn again).

Under the canopy most of the forest beyond the nearest crowns is hidden; above
it the boxes pass and the cost is the boxes' fragments (a trivial shader).
The queries count samples (GL_SAMPLES_PASSED): GL allows one occlusion query
at a time, so a profiled pass that issues them does not count its own.
"""
from __future__ import annotations

from contextlib import contextmanager

import moderngl
import numpy as np

from shared.gl.shaders import load_program
from shared.gl.upload import set_uniforms

# 12 triangles of the unit cube, outward-facing (culling is off: the eye may be inside)
_CUBE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], "f4")
_FACES = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                   [3, 6, 2], [3, 7, 6], [0, 4, 7], [0, 7, 3], [1, 2, 6], [1, 6, 5]], "u4")


# What the renderer keeps from the last frame (these queries, the depth for clip lines in
# client/row_clip.py) is used only while the camera stays this near where it was.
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


class OcclusionCuller:
    """Box queries for tiles; owns its program, cube and queries (released by :meth:`release`)."""

    def __init__(self, ctx: moderngl.Context, max_move: float = MAX_MOVE, max_turn_deg: float = MAX_TURN_DEG):
        self.ctx = ctx
        self.prog = load_program(ctx, "occlusion.vert", "occlusion.frag")
        self.vbo = ctx.buffer(_CUBE.tobytes())
        self.ibo = ctx.buffer(_FACES.tobytes())
        self.vao = ctx.vertex_array(self.prog, [(self.vbo, "3f", "in_position")], self.ibo)
        self.max_move, self.min_cos = float(max_move), float(np.cos(np.radians(max_turn_deg)))
        self._free: list[moderngl.Query] = []
        self._masked = False
        self._pending: list[tuple] = []     # (tile ref, query) issued after the last frame
        self._camera = None                 # (position, forward) of the frame the queries saw

    def _query(self) -> moderngl.Query:
        return self._free.pop() if self._free else self.ctx.query(samples=True)

    def begin(self, frame_uniforms: dict) -> None:
        """Set the view for the boxes drawn until the next begin()."""
        set_uniforms(self.prog, frame_uniforms)

    def box_query(self, bounds: np.ndarray, eye: np.ndarray) -> moderngl.Query | None:
        """Issue a query for the (2, 3) box against the current depth; None if the eye is inside it."""
        lo, hi = np.asarray(bounds, np.float64)
        pad = 0.05 * (hi - lo) + 0.5  # the box of plants, a little generous: a miss would be a hole
        lo, hi = lo - pad, hi + pad
        if np.all(eye >= lo) and np.all(eye <= hi):
            return None
        q = self._query()
        with self._no_writes():
            set_uniforms(self.prog, {"box_min": tuple(lo), "box_size": tuple(hi - lo)})
            with q:
                self.vao.render(moderngl.TRIANGLES)
        return q

    @contextmanager
    def _no_writes(self):
        """Colour and depth writes off inside the block (nests: only the outermost switches)."""
        if self._masked:
            yield
            return
        fbo = self.ctx.fbo
        cmask, dmask, viewport = fbo.color_mask, fbo.depth_mask, self.ctx.viewport
        # moderngl applies a framebuffer's masks when it is bound: bind again after each change
        fbo.color_mask, fbo.depth_mask = (False, False, False, False), False
        fbo.use()
        self.ctx.viewport = viewport
        self._masked = True
        try:
            yield
        finally:
            self._masked = False
            fbo.color_mask, fbo.depth_mask = cmask, dmask
            fbo.use()
            self.ctx.viewport = viewport

    def recycle(self, q: moderngl.Query | None) -> None:
        """Return a query to the pool once its result (or its conditional draw) is used."""
        if q is not None:
            self._free.append(q)

    # ---- the middle ring, one frame late -------------------------------------------------------
    def hidden_tiles(self, position, forward) -> set:
        """Instance tiles the previous frame's queries found hidden, if the camera stayed put."""
        pending, self._pending = self._pending, []
        hidden = set()
        still = camera_stayed(self._camera, position, forward, self.max_move, self.min_cos)
        for ref, q in pending:
            if still and q.samples == 0:
                hidden.add(ref)
            self.recycle(q)
        return hidden

    def query_tiles(self, tiles: list, position, forward) -> None:
        """After the frame: queue box queries of (ref, (2, 3) bounds) tiles for the next frame."""
        eye = np.asarray(position, np.float64)
        self._camera = (eye.copy(), np.asarray(forward, np.float64).copy())
        with self._no_writes():  # one mask switch for all the boxes, not one per box
            for ref, bounds in tiles:
                q = self.box_query(bounds, eye)
                if q is not None:
                    self._pending.append((ref, q))

    def release(self) -> None:
        """Release the cube and drop the queries (moderngl queries go with the context)."""
        for _, q in self._pending:
            self._free.append(q)
        self._pending = []
        for obj in (self.vao, self.vbo, self.ibo):
            obj.release()
        self._free = []  # moderngl queries have no release(); they go with the context
