"""Mipmap chains for alpha-tested textures that keep their coverage.

A plain box filter averages a thin leaf's alpha down below the alpha-test
threshold, so distant foliage dissolves. After Castaño (2010), each level's
alpha is scaled so the fraction of texels passing the test matches level 0.
"""
from __future__ import annotations

import numpy as np


def coverage(alpha: np.ndarray, cutoff: float) -> float:
    """Fraction of texels with alpha (0..1) at or above ``cutoff``."""
    return float(np.mean(alpha >= cutoff))


def _downsample(img: np.ndarray) -> np.ndarray:
    """(H, W, 4) float -> (H/2, W/2, 4): 2x2 box filter, colour weighted by alpha."""
    h, w = img.shape[0] // 2, img.shape[1] // 2
    blocks = img[: 2 * h, : 2 * w].reshape(h, 2, w, 2, 4)
    a = blocks[..., 3:4]
    wsum = a.sum(axis=(1, 3))
    rgb_plain = blocks[..., :3].mean(axis=(1, 3))
    rgb_weighted = (blocks[..., :3] * a).sum(axis=(1, 3)) / np.maximum(wsum, 1e-6)
    # Fully transparent blocks keep their (dilated) colour rather than going black.
    rgb = np.where(wsum > 1e-6, rgb_weighted, rgb_plain)
    return np.concatenate([rgb, a.mean(axis=(1, 3))], axis=-1)


def _scale_to_coverage(alpha: np.ndarray, target: float, cutoff: float) -> np.ndarray:
    lo, hi = 0.0, 4.0
    for _ in range(18):
        mid = 0.5 * (lo + hi)
        if coverage(np.clip(alpha * mid, 0, 1), cutoff) < target:
            lo = mid
        else:
            hi = mid
    # Coverage moves in steps (alpha takes few values at coarse levels): keep
    # whichever bracketing scale, or none, lands nearest the target.
    best = min((lo, hi, 1.0), key=lambda k: abs(coverage(np.clip(alpha * k, 0, 1), cutoff) - target))
    return np.clip(alpha * best, 0.0, 1.0)


def mip_chain(rgba: np.ndarray, cutoff: float | None = 0.5, alpha_max: int = 255) -> list[np.ndarray]:
    """All mip levels of an (H, W, 4) uint8 image, down to 1x1, as uint8 arrays.

    With ``cutoff`` set, each level's alpha is rescaled to keep the alpha-test
    coverage of level 0; ``None`` gives a plain (alpha-weighted) box filter.
    ``alpha_max`` caps the rescaled alpha: billboard atlases keep it below 255 so
    an alpha test at 1.0 hides them at every level (the crossfade's start).
    """
    img = np.asarray(rgba)
    if img.ndim != 3 or img.shape[2] != 4 or img.dtype != np.uint8:
        raise ValueError(f"rgba must be (H, W, 4) uint8, got {img.shape} {img.dtype}")
    h, w = img.shape[:2]
    if h & (h - 1) or w & (w - 1):
        raise ValueError(f"mip_chain needs power-of-two sizes, got {w}x{h}")
    if cutoff is not None and not 0.0 < cutoff < 1.0:
        raise ValueError(f"cutoff {cutoff!r} must be in (0, 1)")
    cur = img.astype(np.float32) / 255.0
    target = coverage(cur[..., 3], cutoff) if cutoff is not None else None
    levels = [img]
    while cur.shape[0] > 1 or cur.shape[1] > 1:
        if cur.shape[0] == 1 or cur.shape[1] == 1:  # non-square tails: repeat the short side
            cur = np.repeat(np.repeat(cur, 2 if cur.shape[0] == 1 else 1, 0), 2 if cur.shape[1] == 1 else 1, 1)
        cur = _downsample(cur)
        if target is not None:
            cur[..., 3] = np.minimum(_scale_to_coverage(cur[..., 3], target, cutoff), alpha_max / 255.0)
        levels.append(np.round(cur * 255.0).astype(np.uint8))
    return levels
