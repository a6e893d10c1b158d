"""Canopy surfaces: a tile's crowns seen from above, as one opaque height field.

Across a forest's canopy the crowns of a tile stack dozens deep along every ray,
and each of their billboards is rasterised whether it shows or not (100 to 250
fragments a pixel on forest-1000). Seen from above, though, a canopy is a surface:
what the eye sees of it is its top. So, once the eye is above a tile's crowns and
the tile is far enough for its detail to be a few pixels, the tile is drawn as a
height field of its crowns' top, textured with the colour, normal and baked
visibility the top-down view of its plants has: one or two fragments a pixel.

The top-down view is rendered by the renderer (``shared.render.passes.surfaces``);
this module turns its depth into the mesh. Pure numpy; holds no GL handles.
"""
from __future__ import annotations

import numpy as np

CELLS = 32   # mesh cells a side: 1.6 to 1.9 m for a 50 m tile and its crowns' reach


def bake_box(bounds) -> tuple[np.ndarray, np.ndarray]:
    """The square ground box (lo (2,), side) a tile's (2, 3) ``bounds`` are baked in (x, z):
    square so that texels are square whatever the crowns' reach on each side."""
    b = np.asarray(bounds, np.float64).reshape(2, 3)
    if not np.all(np.isfinite(b)) or np.any(b[1] < b[0]):
        raise ValueError(f"bounds {b.tolist()} must be finite with lo <= hi")
    side = max(float(np.max(b[1, [0, 2]] - b[0, [0, 2]])), 1e-3)
    centre = 0.5 * (b[0, [0, 2]] + b[1, [0, 2]])
    return centre - side / 2, side


def depth_heights(depth: np.ndarray, top: float, bottom: float) -> tuple[np.ndarray, np.ndarray]:
    """Heights (T, T) and coverage (T, T) bool of a top-down orthographic depth image.

    depth (T, T) window depth in [0, 1], rows bottom first as GL reads them (row 0 at the
    box's largest z), 1.0 where nothing was drawn; the view's near plane lies at ``top`` and
    its far plane at ``bottom`` (world y).
    """
    d = np.asarray(depth, np.float64)
    if d.ndim != 2 or d.shape[0] != d.shape[1]:
        raise ValueError(f"depth must be a square (T, T) image, got shape {d.shape}")
    if not top > bottom:
        raise ValueError(f"top {top!r} must lie above bottom {bottom!r}")
    covered = d < 1.0
    return np.where(covered, top - d * (top - bottom), bottom), covered


def surface_mesh(heights: np.ndarray, covered: np.ndarray, lo, side: float, floor: float,
                 cells: int = CELLS) -> tuple[np.ndarray, np.ndarray]:
    """The height field's mesh: vertices (V, 5) float32 (x, y, z, u, v) and triangles (T, 3) uint32.

    heights, covered (N, N) from :func:`depth_heights` (rows bottom first: row 0 at z = lo + side);
    lo (2,) the box's (x, z) corner, ``side`` its size (m); ``floor`` the height of vertices
    with no crown around them. A vertex takes the highest crown texel within half a cell of it
    (where there is none, the highest among the cells it touches): the field follows the
    crowns and the gaps between them at the cells' scale instead of draping them (the
    texture's coverage cuts the outline finer); cells with no crown texel are left out, and
    the ground shows there.
    """
    h = np.asarray(heights, np.float64)
    c = np.asarray(covered, bool)
    if h.shape != c.shape or h.ndim != 2 or h.shape[0] != h.shape[1]:
        raise ValueError(f"heights {h.shape} and covered {c.shape} must be one square (N, N) shape")
    n = h.shape[0]
    if not (isinstance(cells, int) and 1 <= cells <= n and n % cells == 0):
        raise ValueError(f"cells {cells!r} must divide the image side {n}")
    k = n // cells
    # per cell (cells, cells): its highest crown texel, and whether it has any
    hc = np.where(c, h, -np.inf).reshape(cells, k, cells, k).max(axis=(1, 3))
    has = np.isfinite(hc)
    # a vertex (cells + 1)^2: the highest of the up to four cells around it
    pad = np.full((cells + 2, cells + 2), -np.inf)
    pad[1:-1, 1:-1] = hc
    around = np.maximum.reduce([pad[:-1, :-1], pad[1:, :-1], pad[:-1, 1:], pad[1:, 1:]])
    if k % 2 == 0:
        # the texels within half a cell of each vertex: padded by half a cell, blocks of k
        half = k // 2
        hp = np.full((n + k, n + k), -np.inf)
        hp[half:half + n, half:half + n] = np.where(c, h, -np.inf)
        hv = hp.reshape(cells + 1, k, cells + 1, k).max(axis=(1, 3))
        hv = np.where(np.isfinite(hv), hv, around)
    else:
        hv = around
    hv = np.where(np.isfinite(hv), hv, floor)
    j, i = np.mgrid[0:cells + 1, 0:cells + 1]          # j: row (v), i: column (u)
    u, v = i / cells, j / cells
    x = lo[0] + u * side
    z = lo[1] + (1.0 - v) * side                       # row 0 (v = 0) at the box's largest z
    verts = np.stack([x, hv, z, u, v], -1).reshape(-1, 5).astype(np.float32)
    jj, ii = np.nonzero(has)
    a = jj * (cells + 1) + ii
    quads = np.stack([a, a + 1, a + cells + 2, a + cells + 1], 1)
    tris = np.stack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]], 1).reshape(-1, 3).astype(np.uint32)
    return verts, tris


def front_to_back_orders(triangles: np.ndarray, cells: int = CELLS) -> np.ndarray:
    """(8, T, 3): the mesh's triangles in 8 cell orders, row or column major, each ascending or not.

    triangles (T, 3) as :func:`surface_mesh` gives them (two a cell, cells row by row). The one
    that runs from the eye's side of the tile (:func:`order_for`) lets the depth test reject
    what the nearer crowns hide before it is shaded.
    """
    t = np.asarray(triangles).reshape(-1, 2, 3)
    first = t[:, 0, 0].astype(np.int64)
    row, col = first // (cells + 1), first % (cells + 1)
    out = []
    for major in (0, 1):
        for sr in (1, -1):
            for sc in (1, -1):
                keys = (sc * col, sr * row) if major == 0 else (sr * row, sc * col)
                out.append(t[np.lexsort(keys)].reshape(-1, 3))
    return np.stack(out) if len(t) else np.zeros((8, 0, 3), triangles.dtype)


def order_for(eye, lo, side: float) -> int:
    """Which of :func:`front_to_back_orders` runs front to back for an eye at ``eye`` (3,) over the
    box of corner ``lo`` (x, z) and ``side``: rows (along -z) first when the eye is off the box
    more along z than along x."""
    cx, cz = lo[0] + side / 2, lo[1] + side / 2
    dx, dz = float(eye[0]) - cx, float(eye[2]) - cz
    sr = 1 if dz > 0 else -1          # eye on the +z side: row 0 (largest z) first
    sc = -1 if dx > 0 else 1          # eye on the +x side: the last column first
    major = 0 if abs(dz) >= abs(dx) else 1
    return major * 4 + (0 if sr == 1 else 2) + (0 if sc == 1 else 1)


RELIEF_REACH = 10.0   # metres searched for what hides the sky or the sun from a point of the canopy
SUN_SOFTNESS = 1.0    # metres an occluder must rise above the sun's ray to hide it fully


def _shifted(h: np.ndarray, di: int, dj: int) -> np.ndarray:
    """h moved by (di columns, dj rows): out[j, i] = h[j + dj, i + di]; -inf outside (nothing hides there)."""
    n = h.shape[0]
    out = np.full_like(h, -np.inf)
    js, je = max(0, -dj), min(n, n - dj)
    is_, ie = max(0, -di), min(n, n - di)
    if js < je and is_ < ie:
        out[js:je, is_:ie] = h[js + dj:je + dj, is_ + di:ie + di]
    return out


def _steps(texel: float, reach: float) -> np.ndarray:
    return np.unique(np.round(np.geomspace(1.0, max(reach / texel, 1.0), 10)).astype(int))


def sky_openness(heights: np.ndarray, texel: float, reach: float = RELIEF_REACH) -> np.ndarray:
    """(N, N) share of the sky a point of the height field sees past its neighbours (1 open, 0 shut).

    heights (N, N) metres, rows bottom first as :func:`depth_heights` gives them; ``texel``
    metres a texel. Horizon-based: in 8 directions the steepest rise within ``reach``, the
    sky above it weighted by the cosine (sin^2 of the horizon's elevation hidden).
    """
    h = np.asarray(heights, np.float64)
    if not texel > 0:
        raise ValueError(f"texel {texel!r} must be positive")
    hidden = np.zeros_like(h)
    for a in np.arange(8) * np.pi / 4:
        worst = np.zeros_like(h)
        for k in _steps(texel, reach):
            di, dj = int(round(k * np.cos(a))), int(round(k * np.sin(a)))
            dist = texel * np.hypot(di, dj)
            worst = np.maximum(worst, (_shifted(h, di, dj) - h) / dist)
        hidden += worst ** 2 / (1.0 + worst ** 2)      # sin^2(atan(slope))
    return 1.0 - hidden / 8.0


def sun_openness(heights: np.ndarray, texel: float, sun_dir, reach: float = RELIEF_REACH) -> np.ndarray:
    """(N, N) how visible the sun is from each point of the height field past its neighbours, in [0, 1].

    sun_dir (3,) toward the sun, world frame; texture columns run along +x and rows along -z
    (row 0 at the box's largest z). A point is in shadow where a neighbour toward the sun rises
    above the sun's ray through it, fully once by ``SUN_SOFTNESS`` metres.
    """
    h = np.asarray(heights, np.float64)
    s = np.asarray(sun_dir, np.float64).reshape(3)
    if not np.all(np.isfinite(s)) or np.linalg.norm(s) == 0:
        raise ValueError(f"sun_dir {s.tolist()} must be a finite non-zero vector")
    s = s / np.linalg.norm(s)
    if s[1] <= 0:
        return np.zeros_like(h)
    flat = np.hypot(s[0], s[2])
    if flat < 1e-6:
        return np.ones_like(h)
    dx, dz = s[0] / flat, s[2] / flat
    rise = s[1] / flat                                   # metres up per metre toward the sun
    above = np.full_like(h, -np.inf)
    for k in _steps(texel, reach):
        di, dj = int(round(k * dx)), int(round(-k * dz))  # rows run along -z
        if di == 0 and dj == 0:
            continue
        dist = texel * np.hypot(di, dj)
        above = np.maximum(above, _shifted(h, di, dj) - (h + rise * dist))
    return np.clip(1.0 - above / SUN_SOFTNESS, 0.0, 1.0)


def height_normals(heights: np.ndarray, texel: float) -> np.ndarray:
    """(N, N, 3) unit normals of the height field, world frame (rows along -z), from central differences."""
    h = np.asarray(heights, np.float64)
    gz_rows, gx = np.gradient(h, texel)                  # d/d(row) is d/d(-z)
    n = np.stack([-gx, np.ones_like(h), gz_rows], -1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)
