"""Cameras as pure numpy: view and projection matrices (row-major, column vectors)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _vec3(name: str, v) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be 3 finite numbers, got {v!r}")
    return a


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """(4, 4) world-to-view matrix; the camera looks down its -Z."""
    eye, target, up = _vec3("eye", eye), _vec3("target", target), _vec3("up", up)
    f = target - eye
    if np.linalg.norm(f) < 1e-12:
        raise ValueError("eye and target coincide")
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    if np.linalg.norm(s) < 1e-9:  # looking straight along up: pick another up
        s = np.cross(f, [0.0, 0.0, -1.0] if abs(f[1]) > 0.5 else [0.0, 1.0, 0.0])
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fovy_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    """(4, 4) OpenGL perspective projection; ``fovy_deg`` is the vertical field of view."""
    if not (0 < fovy_deg < 180):
        raise ValueError(f"fovy_deg {fovy_deg!r} must be in (0, 180)")
    if not (0 < near < far) or aspect <= 0:
        raise ValueError(f"need 0 < near ({near}) < far ({far}) and aspect ({aspect}) > 0")
    f = 1.0 / np.tan(np.radians(fovy_deg) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = f / aspect, f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def orthographic(half_w: float, half_h: float, near: float, far: float) -> np.ndarray:
    """(4, 4) OpenGL orthographic projection of the box [-hw, hw] x [-hh, hh] x [-near, -far]."""
    if half_w <= 0 or half_h <= 0 or not (near < far):
        raise ValueError(f"bad orthographic extent: {half_w}, {half_h}, near {near}, far {far}")
    m = np.eye(4)
    m[0, 0], m[1, 1] = 1.0 / half_w, 1.0 / half_h
    m[2, 2] = -2.0 / (far - near)
    m[2, 3] = -(far + near) / (far - near)
    return m


@dataclass
class Camera:
    """A camera: position, target, and a perspective (fov) or orthographic (ortho_height) lens."""

    position: np.ndarray
    target: np.ndarray
    up: tuple = (0.0, 1.0, 0.0)
    fov: float = 40.0
    near: float = 0.1
    far: float = 1000.0
    ortho_height: float | None = None  # half-height of the view volume, metres

    def __post_init__(self):
        self.position = _vec3("position", self.position)
        self.target = _vec3("target", self.target)

    @property
    def is_ortho(self) -> bool:
        return self.ortho_height is not None

    @property
    def forward(self) -> np.ndarray:
        f = self.target - self.position
        return f / np.linalg.norm(f)

    def view(self) -> np.ndarray:
        return look_at(self.position, self.target, self.up)

    def projection(self, aspect: float) -> np.ndarray:
        if self.is_ortho:
            return orthographic(self.ortho_height * aspect, self.ortho_height, self.near, self.far)
        return perspective(self.fov, aspect, self.near, self.far)


def frame_bounds(bounds, direction, fov: float = 30.0, margin: float = 1.05, ortho: bool = False) -> Camera:
    """A camera looking along ``direction`` at a box, with the box's corners in view.

    bounds : (2, 3) min and max corner.  direction : (3,) viewing direction.
    The distance fits the corners' extent across the view (square viewport).
    """
    b = np.asarray(bounds, dtype=np.float64)
    if b.shape != (2, 3) or not np.all(np.isfinite(b)):
        raise ValueError(f"bounds must be finite with shape (2, 3), got {b.shape}")
    d = _vec3("direction", direction)
    if np.linalg.norm(d) < 1e-12:
        raise ValueError("direction must be non-zero")
    d /= np.linalg.norm(d)
    centre = b.mean(0)
    up = (0.0, 0.0, -1.0) if abs(d[1]) > 0.99 else (0.0, 1.0, 0.0)
    corners = np.array([[b[i, 0], b[j, 1], b[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    rot = look_at(centre - d, centre, up)[:3, :3]
    local = (corners - centre) @ rot.T
    half = max(np.abs(local[:, 0]).max(), np.abs(local[:, 1]).max()) * margin
    depth = np.abs(local[:, 2]).max()
    half = max(half, 1e-3)
    dist = depth + half / np.tan(np.radians(fov) / 2.0)
    return Camera(position=centre - d * dist, target=centre, up=up, fov=fov,
                  near=max(dist - depth * 1.5, dist * 1e-3), far=dist + depth * 1.5 + 1e-3,
                  ortho_height=half if ortho else None)
