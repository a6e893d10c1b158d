"""The typed vocabulary both sides speak: a camera for tile selection and a tile reference.

A camera goes from the client's :class:`shared.render.camera.Camera` to a
:class:`CameraView` once, and that one object is what the protocol carries,
what the server session keeps and what :func:`shared.world.tiles.select_tiles`
reads. A tile is named by one :class:`TileRef` (level, x, z, kind) everywhere:
protocol frames, the session's ``have`` set, the client's scene and renderer.
"""
from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

MAX_COORD = 1e7  # metres; a camera further out is a bug upstream, not a place
TILE_KINDS = ("instances", "far", "horizon")


def as_index(name: str, v) -> int:
    try:
        if isinstance(v, (bool, np.bool_)):  # True is an int to Python, never an index
            raise TypeError
        return operator.index(v)
    except TypeError:
        raise ValueError(f"{name} must be an integer, got {v!r}") from None


def as_positive(name: str, v, upper: float = math.inf) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {v!r}") from None
    if not (math.isfinite(f) and 0 < f <= upper):
        raise ValueError(f"{name} must be finite and in (0, {upper:g}], got {v!r}")
    return f


def as_point(name: str, v) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be 3 finite numbers, got {v!r}")
    if np.any(np.abs(a) > MAX_COORD):
        raise ValueError(f"{name} {v!r} has a coordinate beyond {MAX_COORD:g} m")
    return a


class TileRef(NamedTuple):
    """One streamed tile: pyramid key (level, x, z) and payload kind (see TILE_KINDS)."""

    level: int
    x: int
    z: int
    kind: str

    @property
    def key(self) -> tuple[int, int, int]:
        """(level, x, z): the ground tile, whatever its payload kind."""
        return (self.level, self.x, self.z)

    def to_wire(self) -> list:
        return [self.level, self.x, self.z, self.kind]


@dataclass(frozen=True, eq=False)
class CameraView:
    """What tile selection needs of a camera. No roll: up is +Y, as in shared.render.camera.look_at.

    position (3,) metres, direction (3,) (normalised here), fov_y degrees in (0, 180),
    viewport (w, h) pixels, far plane in metres.
    """

    position: np.ndarray
    direction: np.ndarray
    fov_y: float = 60.0
    viewport: tuple[int, int] = (1920, 1080)
    far: float = 3000.0

    def __post_init__(self):
        p, d = as_point("position", self.position), as_point("direction", self.direction)
        n = np.linalg.norm(d)
        if n < 1e-9:
            raise ValueError(f"direction {self.direction!r} has zero length")
        fov = as_positive("fov_y", self.fov_y, 180.0)
        if fov >= 180.0:
            raise ValueError(f"fov_y {self.fov_y!r} must be below 180")
        vp = tuple(as_index("viewport", v) for v in self.viewport) if np.ndim(self.viewport) == 1 else ()
        if len(vp) != 2 or not all(1 <= v <= 65536 for v in vp):
            raise ValueError(f"viewport {self.viewport!r} must be (w, h) in [1, 65536] pixels")
        for k, v in (("position", p), ("direction", d / n), ("fov_y", fov), ("viewport", vp),
                     ("far", as_positive("far", self.far, MAX_COORD))):
            object.__setattr__(self, k, v)

    @property
    def focal_px(self) -> float:
        """viewport_h / (2 tan(fov_y / 2)): pixels per metre at distance 1 m."""
        return self.viewport[1] / (2.0 * math.tan(math.radians(self.fov_y) / 2.0))

    def frustum_planes(self) -> np.ndarray:
        """(4, 3) inward normals of the side planes through the eye (right, left, top, bottom)."""
        # in plain floats, the operations numpy's cross and norm do (a camera update calls this once:
        # on 3-vectors numpy's call overhead was most of the cost); the norm stays numpy's dot
        f0, f1, f2 = self.direction.tolist()
        s = [f1 * 0.0 - f2 * 1.0, f2 * 0.0 - f0 * 0.0, f0 * 1.0 - f1 * 0.0]  # f x (0, 1, 0)
        n = math.sqrt(np.dot(s, s))
        if n < 1e-9:  # straight up/down: same fallback up as look_at
            s = [f1 * -1.0 - f2 * 0.0, f2 * 0.0 - f0 * -1.0, f0 * 0.0 - f1 * 0.0]  # f x (0, 0, -1)
            n = math.sqrt(np.dot(s, s))
        s0, s1, s2 = s[0] / n, s[1] / n, s[2] / n
        u = (s1 * f2 - s2 * f1, s2 * f0 - s0 * f2, s0 * f1 - s1 * f0)  # s x f
        ty = math.tan(math.radians(self.fov_y) / 2.0)
        tx = ty * self.viewport[0] / self.viewport[1]
        return np.array([[tx * f - v for f, v in zip((f0, f1, f2), (s0, s1, s2))],
                         [tx * f + v for f, v in zip((f0, f1, f2), (s0, s1, s2))],
                         [ty * f - v for f, v in zip((f0, f1, f2), u)],
                         [ty * f + v for f, v in zip((f0, f1, f2), u)]])

    def to_wire(self) -> dict:
        return {"position": [float(x) for x in self.position], "direction": [float(x) for x in self.direction],
                "fov": float(self.fov_y), "viewport": [int(v) for v in self.viewport], "far": float(self.far)}

    def same_as(self, other: "CameraView | None", pos_tol: float = 0.01, dir_tol: float = 1e-3) -> bool:
        """Equal within what changes tile selection: saves sending a camera that did not move."""
        return (other is not None and self.viewport == other.viewport and self.fov_y == other.fov_y
                and self.far == other.far and np.all(np.abs(self.position - other.position) < pos_tol)
                and np.all(np.abs(self.direction - other.direction) < dir_tol))
