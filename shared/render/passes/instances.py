"""Per-plant instance data on the GPU: one growable buffer per instanced model or cloud.

Rows are (N, 7) float32: x, y, z, scale | cos yaw, sin yaw, crossfade value (the
geometry's keep fraction or the billboards' alpha threshold); the shaders read
them as ``in_instance`` (vec4) and a vec3 (``in_yaw_keep`` / ``in_yaw_threshold``).
Clouds drawn on screen add the NDC y below which the plant is hidden, ``in_clip``, and the
same for each of its first 16 billboards, ``in_card_clip0..3`` (:mod:`shared.render.hidden_rows`).
"""
from __future__ import annotations

import moderngl
import numpy as np

INSTANCE_FLOATS = 7
INSTANCE_LAYOUT = "4f 3f/i"
CARD_CLIPS = 16
CLIPPED_INSTANCE_FLOATS = INSTANCE_FLOATS + 1 + CARD_CLIPS
CLIPPED_INSTANCE_LAYOUT = "4f 3f 1f 4f 4f 4f 4f/i"
CLIPPED_INSTANCE_NAMES = ("in_instance", "in_yaw_threshold", "in_clip", "in_card_clip0", "in_card_clip1",
                          "in_card_clip2", "in_card_clip3")


class InstanceBuffer:
    """A dynamic buffer that grows (by orphaning) when a frame has more instances than fit."""

    def __init__(self, ctx: moderngl.Context, capacity: int = 1024, floats: int = INSTANCE_FLOATS):
        if floats not in (INSTANCE_FLOATS, CLIPPED_INSTANCE_FLOATS):
            raise ValueError(f"floats {floats!r} must be {INSTANCE_FLOATS} or {CLIPPED_INSTANCE_FLOATS}")
        self.floats = floats
        self.buffer = ctx.buffer(reserve=floats * 4 * max(1, int(capacity)), dynamic=True)

    def fill(self, rows: np.ndarray) -> int:
        """Write (N, floats) rows; returns N."""
        rows = np.ascontiguousarray(rows, dtype="f4")
        if rows.ndim != 2 or rows.shape[1] != self.floats:
            raise ValueError(f"instance rows must be (N, {self.floats}), got {rows.shape}")
        if len(rows) == 0:
            return 0
        raw = rows.tobytes()
        if len(raw) > self.buffer.size:
            self.buffer.orphan(max(len(raw), 2 * self.buffer.size))
        self.buffer.write(raw)
        return len(rows)

    def release(self) -> None:
        self.buffer.release()
