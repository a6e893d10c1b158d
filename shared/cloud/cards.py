"""Tight cards: each billboard drawn as the convex polygon around its coverage.

A billboard's rectangle holds its cluster's footprint with empty margins and
gaps; on a rasteriser that pays per fragment, every empty texel inside the
rectangle still costs a fragment (rectangles rasterised 3.4 to 4.4 times the
pixels their texels covered). Each billboard is cut to the intersection of its
covered texels' bounding slabs in four directions (0, 90, 45 and 135 degrees):
a convex polygon of at most 8 vertices that contains every covered texel, drawn
as a triangle fan. Where the polygon saves less than 30 % of the trimmed
rectangle's area, the trimmed rectangle (2 triangles) is kept instead: on
llvmpipe a fan's inner edges shade their 2x2 pixel quads twice, which ate the
saving of smaller polygons on billboards under ~100 pixels (measured: 64 px
hazel, 16% more fragments than the rectangle at 15% area saved). Measured
gain over whole rectangles: 2 to 10 % of the fragments (the rest of a
billboard's empty texels lie between its leaves, inside any convex outline).
"""
from __future__ import annotations

import weakref

from dataclasses import dataclass

import numpy as np

_DIRS = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [1.0, -1.0]])


@dataclass(frozen=True)
class CardMesh:
    """Cards of a cloud in its own frame.

    positions (V, 3) float32, normals (V, 3) float32 (the billboard's normal),
    uvs (V, 2) float32 atlas coordinates, triangles (T, 3) uint32, card (V,) int32
    (which billboard a vertex belongs to), area_ratio: polygon area over rectangle area.
    """

    positions: np.ndarray
    normals: np.ndarray
    uvs: np.ndarray
    triangles: np.ndarray
    card: np.ndarray
    area_ratio: float


def _clip(poly: np.ndarray, d: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """(K, 2) convex polygon clipped to lo <= d . p <= hi (Sutherland-Hodgman, two half-planes)."""
    for sign, bound in ((1.0, hi), (-1.0, -lo)):
        if len(poly) == 0:
            return poly
        s = sign * (poly @ d) - bound            # <= 0 inside
        out = []
        for i in range(len(poly)):
            a, b, sa, sb = poly[i], poly[(i + 1) % len(poly)], s[i], s[(i + 1) % len(poly)]
            if sa <= 0:
                out.append(a)
            if (sa <= 0) != (sb <= 0):
                out.append(a + (b - a) * (sa / (sa - sb)))
        poly = np.array(out)
    return poly


def _simplify(poly: np.ndarray, eps: float) -> np.ndarray:
    """Drop vertices closer than ``eps`` to their predecessor (clipping leaves near-duplicates)."""
    keep = [poly[0]]
    for p in poly[1:]:
        if np.linalg.norm(p - keep[-1]) > eps:
            keep.append(p)
    if len(keep) > 1 and np.linalg.norm(keep[0] - keep[-1]) <= eps:
        keep.pop()
    return np.array(keep)


# Margin in texels. A mip level l averages 2^l texels a side, so a covered texel's alpha
# reaches up to 2^l - 1 texels past it there: 1 texel cut 9 pixels of leaves off a 16-quad
# cloud of crown-spanning slabs at 128 px (tests/shared/cloud/test_cards.py); 2 cut none, for
# 1 to 3 % more card area.
CARD_PAD = 2.0


def card_polygon(mask: np.ndarray, pad: float = CARD_PAD, min_saving: float = 0.3) -> np.ndarray:
    """Convex polygon (K, 2), 3 <= K <= 8, around the True texels of ``mask`` (h, w).

    Coordinates are in [0, 1]^2 of the mask: x along columns, y along rows from
    row 0. ``pad`` texels of margin keep bilinear and mipmapped edges intact.
    Returns the trimmed rectangle (K = 4) when the octagon saves less than
    ``min_saving`` of its area, and the whole rectangle when nothing is covered.
    """
    mask = np.asarray(mask, bool)
    if mask.ndim != 2 or 0 in mask.shape:
        raise ValueError(f"mask must be a non-empty (h, w) array, got shape {mask.shape}")
    h, w = mask.shape
    full = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return full
    # texel corners of covered texels: centres +- 0.5, in texel units
    cx, cy = xs + 0.5, ys + 0.5
    pts = np.stack([cx, cy], 1)
    rect = np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])
    polys = []
    for dirs in (_DIRS[:2], _DIRS):
        poly = rect
        for d in dirs:
            proj = pts @ d
            reach = 0.5 * np.abs(d).sum() + pad   # a texel's half extent along d, plus the margin
            poly = _clip(poly, d, proj.min() - reach, proj.max() + reach)
        polys.append(_simplify(poly, 1e-6 * max(w, h)))
    trimmed, octagon = polys

    def area(p):
        x, y = p[:, 0], p[:, 1]
        return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))

    best = octagon if area(octagon) < (1.0 - min_saving) * area(trimmed) else trimmed
    return best / np.array([w, h])


# Cards of the clouds in use, by object: every far tile a client merges reuses its species'
# coarse clouds, and tracing them costs 60 % of a merge. Dropped with the cloud.
_CARDS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def cloud_cards(cloud, pad: float = CARD_PAD) -> CardMesh:
    """The tight cards of every billboard of ``cloud`` (a :class:`shared.cloud.asset.BillboardCloud`),
    remembered per cloud object (its atlases and rects must not change after the first call)."""
    key = float(pad)
    cached = _CARDS.get(cloud, {})
    if key in cached:
        return cached[key]
    mesh = _trace_cards(cloud, key)
    _CARDS.setdefault(cloud, {})[key] = mesh
    return mesh


def _trace_cards(cloud, pad: float) -> CardMesh:
    H, W = cloud.color.shape[:2]
    alpha = cloud.color[..., 3] > 0
    pos, nrm, uvs, tris, card = [], [], [], [], []
    rect_area = poly_area = 0.0
    base = 0
    for i in range(cloud.n_billboards):
        u0, v0, u1, v1 = (float(x) for x in cloud.rects[i])
        # atlas uv has v up from the bottom row; the image's row 0 is its top
        x0, x1 = int(np.floor(u0 * W + 1e-6)), int(np.ceil(u1 * W - 1e-6))
        y0, y1 = int(np.floor((1.0 - v1) * H + 1e-6)), int(np.ceil((1.0 - v0) * H - 1e-6))
        if x1 <= x0 or y1 <= y0:
            st = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
        else:
            sub = alpha[y0:y1, x0:x1][::-1]       # rows from the rectangle's v0 edge
            st = card_polygon(sub, pad)
        c = cloud.corners[i].astype(np.float64)
        p = c[0] + st[:, :1] * (c[1] - c[0]) + st[:, 1:] * (c[3] - c[0])
        pos.append(p)
        nrm.append(np.repeat(cloud.normals[i][None], len(st), 0))
        uvs.append(np.stack([u0 + st[:, 0] * (u1 - u0), v0 + st[:, 1] * (v1 - v0)], 1))
        k = len(st)
        tris.append(base + np.stack([np.zeros(k - 2, int), np.arange(1, k - 1), np.arange(2, k)], 1))
        card.append(np.full(k, i))
        base += k
        x, y = st[:, 0], st[:, 1]
        poly_area += 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
        rect_area += 1.0
    if not pos:
        z = np.zeros((0, 3), np.float32)
        return CardMesh(z, z, np.zeros((0, 2), np.float32), np.zeros((0, 3), np.uint32), np.zeros(0, np.int32), 1.0)
    return CardMesh(np.concatenate(pos).astype(np.float32), np.concatenate(nrm).astype(np.float32),
                    np.concatenate(uvs).astype(np.float32), np.concatenate(tris).astype(np.uint32),
                    np.concatenate(card).astype(np.int32), poly_area / max(rect_area, 1e-12))
