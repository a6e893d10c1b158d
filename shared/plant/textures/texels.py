"""The texel grid every texture shares: float32 planes, argument checks, packing.

Colours are planar float32 arrays (3, size, size); a finished texture is an
RGBA uint8 (size, size, 4) array (see the package docs for texture space).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

_F = np.float32


def _check_size(size) -> int:
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)):
        raise ValueError(f"size must be an int power of two >= 8, got {size!r}")
    size = int(size)
    if size < 8 or size & (size - 1):
        raise ValueError(f"size must be a power of two >= 8, got {size!r}")
    return size


def _check_color(color) -> np.ndarray | None:
    if color is None:
        return None
    try:
        c = np.asarray(color, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"color must be three numbers in 0..255, got {color!r}") from None
    if c.shape != (3,) or not np.all(np.isfinite(c)) or c.min() < 0 or c.max() > 255:
        raise ValueError(f"color must be three numbers in 0..255, got {color!r}")
    return c.astype(_F)


def _uv(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Texel-centre coordinates: u (1, size) along columns, v (size, 1) along rows."""
    t = (np.arange(size, dtype=_F) + _F(0.5)) / _F(size)
    return t[None, :], t[:, None]


def _smoothstep(e0: float, e1: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - _F(e0)) * _F(1.0 / (e1 - e0)), 0, 1)
    return t * t * (3 - 2 * t)


def _rgb(c) -> np.ndarray:
    """A colour (3,) as a planar (3, 1, 1) float32 array."""
    return np.asarray(c, _F).reshape(3, 1, 1)


def _mix(a, b, t: np.ndarray) -> np.ndarray:
    """Blend colours ``a`` -> ``b`` (each (3,) or (3, H, W)) by ``t`` (H, W)."""
    a = a if isinstance(a, np.ndarray) and a.ndim == 3 else _rgb(a)
    b = b if isinstance(b, np.ndarray) and b.ndim == 3 else _rgb(b)
    return a + (b - a) * t


def _emboss(height: np.ndarray, strength: float) -> np.ndarray:
    """Shade factor (~1), (size, size), for a height field lit from one side.

    ``np.roll`` wraps around, so the shading stays tileable; the gradient is
    scaled by size so a 512 texture looks as deep as a 256 one.
    """
    scale = _F(strength * height.shape[0] / 256.0)
    gx = height - np.roll(height, 1, axis=1)
    gy = height - np.roll(height, 1, axis=0)
    return np.clip(1 + scale * (gx + _F(0.5) * gy), 0.3, 1.7)


def _to_uint8(rgb: np.ndarray, alpha: np.ndarray | None) -> np.ndarray:
    """Pack planar RGB (3, size, size) in 0..255 and alpha (size, size) in 0..1.

    ``alpha=None`` means opaque. Returns (size, size, 4) uint8.
    """
    size = rgb.shape[1]
    out = np.empty((size, size, 4), np.uint8)
    out[..., :3] = np.clip(rgb + _F(0.5), 0, 255).astype(np.uint8).transpose(1, 2, 0)
    if alpha is None:
        out[..., 3] = 255
    else:
        out[..., 3] = np.clip(alpha * _F(255) + _F(0.5), 0, 255).astype(np.uint8)
    return out


def save_png(texture: np.ndarray, path) -> Path:
    """Write an RGBA (H, W, 4) uint8 texture as a PNG, rows as stored; returns the path."""
    from PIL import Image

    tex = np.asarray(texture)
    if tex.ndim != 3 or tex.shape[2] != 4 or tex.dtype != np.uint8:
        raise ValueError(f"texture must be (H, W, 4) uint8, got {tex.shape} {tex.dtype}")
    path = Path(path)
    Image.fromarray(tex, "RGBA").save(path)
    return path
