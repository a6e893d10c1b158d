"""The scene's light: a sun and a two-colour hemisphere ambient (no GL handles)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def sun_direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """(3,) unit vector toward the sun; azimuth from +X toward +Z, elevation above the horizon."""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([np.cos(el) * np.cos(az), np.sin(el), np.cos(el) * np.sin(az)])


@dataclass
class Light:
    sun_dir: np.ndarray = None
    sun_color: tuple = (1.0, 0.96, 0.88)
    sky_color: tuple = (0.32, 0.38, 0.46)
    ground_color: tuple = (0.16, 0.14, 0.10)

    def __post_init__(self):
        d = sun_direction(35.0, 50.0) if self.sun_dir is None else np.asarray(self.sun_dir, dtype=np.float64)
        if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-9:
            raise ValueError(f"sun_dir must be a non-zero 3-vector, got {self.sun_dir!r}")
        self.sun_dir = d / np.linalg.norm(d)

    def uniforms(self) -> dict:
        return {
            "sun_dir": tuple(self.sun_dir),
            "sun_color": tuple(self.sun_color),
            "sky_color": tuple(self.sky_color),
            "ground_color": tuple(self.ground_color),
        }
