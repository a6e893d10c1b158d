"""Camera paths for fly-throughs: keyframes with heights above the ground."""
from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from shared.render.camera import Camera
from shared.world.terrain import height


@dataclass
class CameraPath:
    world: str | None
    positions: np.ndarray   # (K, 3): x, metres above ground, z
    targets: np.ndarray     # (K, 3)
    fov: float = 60.0
    far: float = 3000.0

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
        return cls(d.get("world"), pos, tgt, float(d.get("fov", 60.0)), float(d.get("far", 3000.0)))

    def camera(self, world, t: float, near: float = 0.2) -> Camera:
        """The camera at t in [0, 1] (piecewise linear, smoothed at keyframes)."""
        k = len(self.positions) - 1
        x = float(np.clip(t, 0.0, 1.0)) * k
        i = min(int(x), k - 1)
        f = x - i
        f = f * f * (3 - 2 * f)
        p = self.positions[i] * (1 - f) + self.positions[i + 1] * f
        q = self.targets[i] * (1 - f) + self.targets[i + 1] * f
        p = p.copy(); q = q.copy()
        p[1] += float(height(world, p[0], p[2]))
        q[1] += float(height(world, q[0], q[2]))
        return Camera(position=p, target=q, fov=self.fov, near=near, far=self.far)
