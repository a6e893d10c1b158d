"""Camera paths for fly-throughs: keyframes with heights above the ground.

A keyframe may also give the sun as [azimuth, elevation] degrees
(:func:`shared.render.lighting.sun_direction`); :meth:`CameraPath.sun` follows
it along the path.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from shared.render.camera import Camera
from shared.render.lighting import sun_direction
from shared.world.terrain import height


@dataclass
class CameraPath:
    """A camera path of keyframes (positions and targets in metres above the ground, optional suns)."""
    world: str | None
    positions: np.ndarray   # (K, 3): x, metres above ground, z
    targets: np.ndarray     # (K, 3)
    fov: float = 60.0
    far: float = 3000.0
    suns: np.ndarray | None = None   # (K, 2): sun azimuth, elevation (degrees) per keyframe

    @classmethod
    def load(cls, ref: str | Path) -> "CameraPath":
        """A path file, or the name of a shipped path (a built-in world's name)."""
        p = Path(ref)
        if p.is_file():
            text = p.read_text()
        else:
            try:
                text = (resources.files("client") / "paths" / f"{ref}.json").read_text()
            except FileNotFoundError:
                raise ValueError(f"camera path {ref!r}: no such file and no shipped path of that name") from None
        try:
            d = json.loads(text)
            kf = d["keyframes"]
            pos = np.array([k["position"] for k in kf], float)
            tgt = np.array([k["target"] for k in kf], float)
        except (ValueError, KeyError, TypeError) as err:
            raise ValueError(f"camera path {ref!r} is malformed: {err}") from None
        if len(kf) < 2 or pos.shape[1:] != (3,) or tgt.shape != pos.shape or not np.all(np.isfinite(pos)):
            raise ValueError(f"camera path {ref!r} needs at least two keyframes of 3 finite numbers")
        suns = None
        if any("sun" in k for k in kf):
            try:
                suns = np.array([k["sun"] for k in kf], float)
            except (KeyError, ValueError, TypeError) as err:
                raise ValueError(f"camera path {ref!r}: a sun on one keyframe needs one on all: {err}") from None
            if suns.shape != (len(kf), 2) or not np.all(np.isfinite(suns)):
                raise ValueError(f"camera path {ref!r}: sun must be [azimuth, elevation] degrees")
        return cls(d.get("world"), pos, tgt, float(d.get("fov", 60.0)), float(d.get("far", 3000.0)), suns)

    def _at(self, t: float) -> tuple[int, float]:
        """Segment index and its smoothed fraction at t in [0, 1]."""
        k = len(self.positions) - 1
        x = float(np.clip(t, 0.0, 1.0)) * k
        i = min(int(x), k - 1)
        f = x - i
        return i, f * f * (3 - 2 * f)

    def sun(self, t: float) -> np.ndarray | None:
        """(3,) unit vector toward the sun at t, or None when the path gives no sun."""
        if self.suns is None:
            return None
        i, f = self._at(t)
        az, el = self.suns[i] * (1 - f) + self.suns[i + 1] * f
        return sun_direction(float(az), float(el))

    def camera(self, world, t: float, near: float = 0.2) -> Camera:
        """The camera at t in [0, 1] (piecewise linear, smoothed at keyframes)."""
        i, f = self._at(t)
        p = self.positions[i] * (1 - f) + self.positions[i + 1] * f
        q = self.targets[i] * (1 - f) + self.targets[i + 1] * f
        p = p.copy(); q = q.copy()
        p[1] += float(height(world, p[0], p[2]))
        q[1] += float(height(world, q[0], q[2]))
        return Camera(position=p, target=q, fov=self.fov, near=near, far=self.far)
