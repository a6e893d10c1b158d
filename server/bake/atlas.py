"""Atlas layout and post-processing (pure numpy).

Texel density is the same for every billboard, so a rectangle's area is
proportional to its billboard's. Shelf packing; the power-of-two atlas is as
small as holds the billboards at the texel target (:func:`atlas_size_for`).
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage



def shelf_pack(sizes: np.ndarray, width: int, padding: int) -> np.ndarray | None:
    """Place (N, 2) integer (w, h) rectangles on shelves in a ``width``-wide strip.

    Returns (N, 2) lower-left corners, or None when a rectangle is wider than the strip.
    The strip's height is the caller's to check: max(y + h).
    """
    order = np.argsort(-sizes[:, 1], kind="stable")
    pos = np.zeros_like(sizes)
    x = y = shelf_h = 0
    for i in order:
        w, h = sizes[i]
        if w + 2 * padding > width:
            return None
        if x + w + 2 * padding > width:
            y += shelf_h
            x, shelf_h = 0, 0
        pos[i] = (x + padding, y + padding)
        x += w + 2 * padding
        shelf_h = max(shelf_h, h + 2 * padding)
    return pos


def atlas_size_for(extents: np.ndarray, density: float, min_size: int, max_size: int, padding: int = 4,
                   fill: float = 0.8) -> int:
    """The smallest power-of-two atlas side, within [min_size, max_size], that holds
    billboards of (N, 2) metric extents at ``density`` texels per metre, assuming the
    packer fills ``fill`` of it: the atlas follows the budget and the texel target."""
    ext = np.asarray(extents, np.float64)
    if not density > 0:
        raise ValueError(f"density {density!r} must be > 0")
    if min_size > max_size:
        raise ValueError(f"min_size {min_size!r} must be <= max_size {max_size!r}")
    texels = float(np.prod(ext * density + 2 * padding, axis=1).sum())
    size = min_size
    while size < max_size and size * size * fill < texels:
        size *= 2
    # The fill is a guess: a few large rectangles leave more of a shelf empty (two squares
    # of 0.6 of the side fill 0.72 and do not fit side by side). Packed, then, to be sure.
    while size < max_size and layout(ext, size, padding, max_density=density)[1] < 0.97 * density:
        size *= 2
    return size


def layout(extents: np.ndarray, atlas_size: int = 1024, padding: int = 4, min_texels: int = 4,
           max_density: float | None = None):
    """Rectangles for billboards of the given (N, 2) metric extents in a square atlas.

    Returns (rects_px (N, 4) int x, y, w, h with origin bottom-left, texels_per_metre).
    The density is the largest that fits (within 3 %), at most ``max_density``.
    """
    ext = np.asarray(extents, np.float64)
    if ext.ndim != 2 or ext.shape[1] != 2 or np.any(~np.isfinite(ext)) or np.any(ext <= 0):
        raise ValueError(f"extents must be (N, 2) positive, got shape {ext.shape}")
    if atlas_size & (atlas_size - 1) or atlas_size < 16:
        raise ValueError(f"atlas_size {atlas_size!r} must be a power of two >= 16")
    area = float((ext[:, 0] * ext[:, 1]).sum())
    density = np.sqrt(0.85 * atlas_size ** 2 / area)  # start optimistic, shrink until it fits
    if max_density is not None:
        density = min(density, float(max_density))
    for _ in range(200):
        sizes = np.maximum(np.ceil(ext * density).astype(np.int64), min_texels)
        pos = shelf_pack(sizes, atlas_size, padding)
        if pos is not None and (pos[:, 1] + sizes[:, 1] + padding).max() <= atlas_size:
            return np.hstack([pos, sizes]), float(density)
        density *= 0.97
    raise ValueError(f"{len(ext)} billboards do not fit a {atlas_size}^2 atlas")


def nearest_inside(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(iy, ix) index arrays of the nearest texel inside ``mask`` for every texel."""
    if not mask.any():
        h, w = mask.shape
        return np.mgrid[0:h, 0:w]
    # Indices only: scipy's distances at 2048^2 cost four times the indices (1.5 s against 0.37 s).
    iy, ix = ndimage.distance_transform_edt(~mask, return_distances=False, return_indices=True)
    return iy, ix


def nearest_flat(mask: np.ndarray) -> np.ndarray:
    """(H * W,) int32 flat index of the nearest texel inside ``mask`` for every texel."""
    iy, ix = nearest_inside(mask)
    return (iy * np.int32(mask.shape[1]) + ix).ravel()


def dilate_rgba(img: np.ndarray, nearest: np.ndarray, alpha: np.ndarray | None = None) -> np.ndarray:
    """Fill every texel of an (H, W, 4) uint8 image with its nearest texel inside the mask
    (:func:`nearest_flat` indices), so filtering near edges never mixes in the clear colour,
    and replace the alpha by (H, W) ``alpha`` when given. A texel moves as one uint32: at
    2048^2 five times faster than indexing rows and columns of the channels."""
    img = np.ascontiguousarray(img, np.uint8)
    if img.ndim != 3 or img.shape[2] != 4 or nearest.shape != (img.shape[0] * img.shape[1],):
        raise ValueError(f"image {img.shape} must be (H, W, 4) with one index per texel, got {nearest.shape}")
    out = img.view(np.uint32).reshape(-1)[nearest].view(np.uint8).reshape(img.shape)
    if alpha is not None:
        out[..., 3] = alpha
    return out


def smooth_normals(normal: np.ndarray, mask: np.ndarray, sigma: float, reach: int) -> np.ndarray:
    """An (H, W, 4) uint8 normal atlas with its covered texels' normals averaged by a Gaussian
    of ``sigma`` texels over the (H, W) bool ``mask``, renormalised; alpha and uncovered texels
    kept. The kernel reaches at most ``reach`` texels (half the gap between two rectangles, so
    no rectangle mixes in its neighbour's). ``sigma`` 0 returns the atlas unchanged.

    Why: a slice texel's normal is the frontmost leaf's, noise at texel scale that no lossy
    codec keeps (WebP turned it by 14 degrees on average); the mean normal of a texel's
    neighbourhood is what the aggregate foliage's light follows at the distance slices are drawn.
    """
    normal = np.asarray(normal)
    mask = np.asarray(mask, bool)
    if normal.ndim != 3 or normal.shape[2] != 4 or normal.dtype != np.uint8 or mask.shape != normal.shape[:2]:
        raise ValueError(f"normal {normal.shape} {normal.dtype} must be (H, W, 4) uint8 with an (H, W) mask, "
                         f"got mask {mask.shape}")
    if not (np.isfinite(sigma) and sigma >= 0) or not (isinstance(reach, int) and reach >= 1):
        raise ValueError(f"sigma {sigma!r} must be >= 0 and reach {reach!r} an int >= 1")
    if sigma == 0:
        return normal.copy()
    truncate = min(4.0, reach / sigma)  # scipy's kernel radius is int(truncate * sigma + 0.5)
    w = mask.astype(np.float32)
    n = normal[..., :3].astype(np.float32) * (2.0 / 255.0) - 1.0
    mean = np.stack([ndimage.gaussian_filter(n[..., i] * w, sigma, truncate=truncate) for i in range(3)], -1)
    mean /= np.maximum(np.linalg.norm(mean, axis=-1, keepdims=True), 1e-6)
    out = normal.copy()
    enc = np.clip(np.rint((mean + 1.0) * 127.5), 0, 255).astype(np.uint8)
    out[..., :3] = np.where(mask[..., None], enc, normal[..., :3])
    return out
