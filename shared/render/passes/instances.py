"""Per-plant instance data on the GPU: one growable buffer per instanced model or cloud.

Rows are (N, 7) float32: x, y, z, scale | cos yaw, sin yaw, crossfade value (the
geometry's keep fraction or the billboards' alpha threshold); the shaders read
them as ``in_instance`` (vec4) and a vec3 (``in_yaw_keep`` / ``in_yaw_threshold``).
"""
from __future__ import annotations

import moderngl
import numpy as np

INSTANCE_FLOATS = 7
INSTANCE_LAYOUT = "4f 3f/i"


class InstanceBuffer:
    """A dynamic buffer that grows (by orphaning) when a frame has more instances than fit."""

    def __init__(self, ctx: moderngl.Context, capacity: int = 1024):
        self.buffer = ctx.buffer(reserve=INSTANCE_FLOATS * 4 * max(1, int(capacity)), dynamic=True)

    def fill(self, rows: np.ndarray) -> int:
        """Write (N, 7) rows; returns N."""
        rows = np.ascontiguousarray(rows, dtype="f4")
        if rows.ndim != 2 or rows.shape[1] != INSTANCE_FLOATS:
            raise ValueError(f"instance rows must be (N, {INSTANCE_FLOATS}), got {rows.shape}")
        if len(rows) == 0:
            return 0
        raw = rows.tobytes()
        if len(raw) > self.buffer.size:
            self.buffer.orphan(max(len(raw), 2 * self.buffer.size))
        self.buffer.write(raw)
        return len(rows)

    def release(self) -> None:
        self.buffer.release()
