"""The dithered alpha of every baked atlas: a function of coverage alone.

Baker and decoder share it, so an atlas's alpha never travels: the wire sends
the coverage mask (one bit a texel) and the receiver rebuilds the same bytes.
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np


@lru_cache(maxsize=8)
def _noise_levels(h: int, w: int) -> np.ndarray:
    levels = np.round(128.0 + interleaved_noise(h, w) * 126.0).astype(np.uint8)
    levels.flags.writeable = False  # shared by every caller
    return levels


def interleaved_noise(h: int, w: int) -> np.ndarray:
    """(H, W) float in [0, 1): interleaved gradient noise (Jimenez 2014).

    Well spread at every threshold, so lowering the alpha test reveals a
    billboard evenly rather than in blobs.
    """
    # Broadcast rows against columns: the same float64 operations per texel as a full
    # grid, without building two (H, W) index arrays (1.6 s of a 2048 atlas's bake).
    y = np.arange(h, dtype=np.float64)[:, None]
    x = np.arange(w, dtype=np.float64)[None, :]
    return np.mod(52.9829189 * np.mod(0.06711056 * x + 0.00583715 * y, 1.0), 1.0)


def dither_alpha(coverage: np.ndarray) -> np.ndarray:
    """(H, W) bool coverage -> (H, W) uint8 alpha: 0 outside, 0.5 + noise / 2 inside
    (128..254, never 255), so an alpha test at 1.0 shows nothing and one at 0.5
    shows the full coverage."""
    coverage = np.asarray(coverage, bool)
    if coverage.ndim != 2:
        raise ValueError(f"coverage must be (H, W), got shape {coverage.shape}")
    # a few atlas sizes recur (clouds and horizon tiles): their noise is computed once
    return np.where(coverage, _noise_levels(*coverage.shape), np.uint8(0))
