"""The screen rows that nearer surfaces hide below each object, from a finished frame's depth.

Seen from above a dense canopy, every crown's top shows over its nearer neighbours, so almost
no plant is hidden whole (docs/results.md, "Where the fragments go"): what is hidden is the
lower part of each crown, and a CPU rasteriser pays for it fragment by fragment even when the
depth test rejects it. Here each object gets a horizontal clip line on screen: everything of it
below the line lies behind what the depth buffer already holds there, so the vertex shader's
``gl_ClipDistance`` cuts it off before it is rasterised. The test is conservative for the frame
whose depth it reads: a cell of the screen counts as hiding an object only where the farthest
depth in it is nearer than the object's nearest point, and the line stops at the first cell row,
from the object's bottom up, where some cell across the object's columns does not.

Depth here is window depth in [0, 1], rows from the bottom of the screen (OpenGL's order).
"""
from __future__ import annotations

import functools

import numpy as np

NO_CLIP = -2.0   # a clip line below the screen: nothing is cut


def transform(points: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """(..., 3) points (w = 1) or (..., 4) homogeneous ones through a (R, 4) matrix: (..., R).

    Written out column by column: a (10^4, 4) @ (4, 4) matmul goes to OpenBLAS's threads, which
    on 2 cores busy with llvmpipe's rasteriser took 13 to 23 ms where this takes about 1.
    """
    p = np.asarray(points)
    m = np.asarray(matrix, p.dtype if p.dtype in (np.float32, np.float64) else np.float64)
    k = p.shape[-1]
    if k not in (3, 4) or m.ndim != 2 or m.shape[1] != 4:
        raise ValueError(f"transform needs (..., 3 or 4) points and an (R, 4) matrix, got {p.shape} and {m.shape}")
    cols = []
    for r in range(m.shape[0]):
        acc = p[..., 0] * m[r, 0] + p[..., 1] * m[r, 1] + p[..., 2] * m[r, 2]
        cols.append(acc + (p[..., 3] * m[r, 3] if k == 4 else m[r, 3]))
    return np.stack(cols, axis=-1)


def depth_cells(depth: np.ndarray, cell: int) -> np.ndarray:
    """(H, W) window depth -> (ceil(H / cell), ceil(W / cell)) farthest depth of each cell.

    Pixels past the last whole cell pad with 1.0 (the far plane): they hide nothing.
    """
    depth = np.asarray(depth, np.float32)
    if depth.ndim != 2 or depth.size == 0:
        raise ValueError(f"depth must be a non-empty (H, W) array, got shape {depth.shape}")
    if not isinstance(cell, (int, np.integer)) or cell < 1:
        raise ValueError(f"cell {cell!r} must be a positive int")
    h, w = depth.shape
    nr, nc = -(-h // cell), -(-w // cell)
    if (nr * cell, nc * cell) != (h, w):
        depth = np.pad(depth, ((0, nr * cell - h), (0, nc * cell - w)), constant_values=1.0)
    # rows first, then columns: two contiguous reductions (a 1024 x 768 frame in 4 x 4 cells: 3 ms, not 9)
    return depth.reshape(nr, cell, w if w == nc * cell else nc * cell).max(axis=1).reshape(nr, nc, cell).max(axis=2)


def reproject_cells(cells: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Cells of one view's depth as another view sees them: (nr, nc) -> (nr, nc).

    ``before``, ``after``: (4, 4) world -> clip matrices of the two views. Each cell's farthest
    point (its centre at its depth) moves to where ``after`` sees it and covers the cells that its
    own cell, moved there whole, meets. A cell that no
    point covers (what the move uncovers, or the screen's new edge) hides nothing: 1.0. So the
    same view gives the same cells back.
    """
    cells = np.asarray(cells, np.float32)
    nr, nc = cells.shape
    ys, xs = np.meshgrid((np.arange(nr) + 0.5) / nr * 2 - 1, (np.arange(nc) + 0.5) / nc * 2 - 1, indexing="ij")
    ndc = np.stack([xs.ravel(), ys.ravel(), cells.ravel().astype(np.float64) * 2 - 1, np.ones(xs.size)], axis=1)
    world = transform(ndc, np.linalg.inv(np.asarray(before, np.float64)))
    clip = transform(world, after)
    # far-plane cells (the sky) hide nothing wherever they land, so they need not move
    ok = (np.abs(world[:, 3]) > 1e-12) & (clip[:, 3] * world[:, 3] > 1e-9) & (cells.ravel() < 1.0)
    p = clip[ok, :3] / clip[ok, 3:4]
    u, v = (p[:, 0] + 1) / 2 * nc, (p[:, 1] + 1) / 2 * nr
    z = np.clip(p[:, 2] * 0.5 + 0.5, 0.0, 1.0)
    out = np.full(nr * nc, -1.0)
    # the moved cell [u - 1/2, u + 1/2) meets at most two cells a side (one when it lands square)
    eps = 1e-6
    ca, ra = np.floor(u - 0.5 + eps).astype(np.int64), np.floor(v - 0.5 + eps).astype(np.int64)
    for col, on_c in ((ca, ca >= 0), (ca + 1, ca + 1 < u + 0.5 - eps)):
        for row, on_r in ((ra, ra >= 0), (ra + 1, ra + 1 < v + 0.5 - eps)):
            on = on_c & on_r & (col >= 0) & (col < nc) & (row >= 0) & (row < nr)
            np.maximum.at(out, row[on] * nc + col[on], z[on])
    return np.where(out < 0, 1.0, out).reshape(nr, nc).astype(np.float32)


def column_max_table(cells: np.ndarray) -> np.ndarray:
    """Sparse table of the farthest depth over column ranges, (L, nr, nc): ``table[l, r, c]`` is
    the max of ``cells[r, c:c + 2**l]`` (ranges past the edge pad far), so any range of columns
    is the max of two entries."""
    cells = np.asarray(cells, np.float32)
    nr, nc = cells.shape
    levels = [cells]
    while (2 << (len(levels) - 1)) <= nc:
        k = 1 << (len(levels) - 1)
        prev = levels[-1]
        levels.append(np.concatenate([np.maximum(prev[:, :-k], prev[:, k:]), np.ones((nr, k), np.float32)], axis=1))
    return np.stack(levels)


def hidden_below(table: np.ndarray, extent: np.ndarray, nearest: np.ndarray,
                 margin_px: float = 2.0, cell: int = 8, height_px: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Clip lines and wholly hidden objects.

    table    (L, nr, nc) column_max_table of the cells (nr rows of ``cell`` pixels, bottom first)
    extent   (N, 4) NDC x0, x1, y0, y1 of each object's screen rectangle
    nearest  (N,) window depth of each object's nearest point; NaN: not testable (never clipped)

    Returns (clip (N,) NDC y: everything of the object below it is hidden, :data:`NO_CLIP`
    where nothing is; hidden (N,) bool: the whole rectangle is). The line is lowered by
    ``margin_px`` pixels (of a screen ``height_px`` tall, default nr * cell) as slack for
    rounding at the cells' edges.
    """
    extent = np.asarray(extent, np.float64).reshape(-1, 4)
    nearest = np.asarray(nearest, np.float64).reshape(-1)
    if len(extent) != len(nearest):
        raise ValueError(f"extent {extent.shape} and nearest {nearest.shape} must have one row per object")
    n = len(extent)
    clip, hidden = np.full(n, NO_CLIP), np.zeros(n, bool)
    if n == 0:
        return clip, hidden
    _, nr, nc = table.shape
    height_px = nr * cell if height_px is None else int(height_px)
    x0, x1, y0, y1 = extent.T
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(nearest) & np.all(np.isfinite(extent), axis=1) & (x1 >= -1) & (x0 <= 1) & (y1 >= -1) & (y0 <= 1)
    i = np.flatnonzero(ok)
    c0 = np.clip(np.floor((x0[i] + 1) / 2 * nc), 0, nc - 1).astype(np.int64)
    c1 = np.clip(np.floor((x1[i] + 1) / 2 * nc), 0, nc - 1).astype(np.int64)
    r0 = np.clip(np.floor((y0[i] + 1) / 2 * nr), 0, nr - 1).astype(np.int64)
    r1 = np.clip(np.floor((y1[i] + 1) / 2 * nr), 0, nr - 1).astype(np.int64)
    lev = np.floor(np.log2(c1 - c0 + 1)).astype(np.int64)
    c2 = c1 - (1 << lev) + 1
    z = nearest[i]
    # climb each object's rows from its bottom while every cell across its columns hides it
    row = r0.copy()
    act = np.arange(len(i))
    while len(act):
        r = row[act]
        far = np.maximum(table[lev[act], r, c0[act]], table[lev[act], r, c2[act]])
        act = act[far < z[act]]
        row[act] += 1
        act = act[(row[act] < nr) & (row[act] <= r1[act])]
    hidden[i] = row > r1
    line = row * cell - margin_px
    cut = (row > r0) & (line > 0)
    clip[i[cut]] = line[cut] / height_px * 2 - 1
    return clip, hidden


def _rect_and_depth(clip: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., J, 4) clip coordinates of J points -> ((..., 4) NDC x0, x1, y0, y1 of their
    rectangle, (...) window depth of the nearest), NaN where a point is not in front of the eye."""
    w = clip[..., 3]
    ahead = w > 1e-6
    inv = 1.0 / np.where(ahead, w, 1.0)
    x, y, z = clip[..., 0] * inv, clip[..., 1] * inv, clip[..., 2] * inv
    if x.shape[-1] <= 8:   # a few points each: pairwise, numpy's reductions over a short last axis are slow
        lo = lambda v: functools.reduce(np.minimum, [v[..., j] for j in range(v.shape[-1])])  # noqa: E731
        hi = lambda v: functools.reduce(np.maximum, [v[..., j] for j in range(v.shape[-1])])  # noqa: E731
        front = functools.reduce(np.logical_and, [ahead[..., j] for j in range(ahead.shape[-1])])
    else:
        lo, hi = (lambda v: v.min(-1)), (lambda v: v.max(-1))
        front = ahead.all(-1)
    extent = np.stack([lo(x), hi(x), lo(y), hi(y)], axis=-1)
    nearest = lo(z) * 0.5 + 0.5
    extent[~front] = np.nan
    return extent, np.where(front & (nearest >= 0) & (nearest <= 1), nearest, np.nan)


def instance_bounds(points: np.ndarray, rows: np.ndarray, view_proj: np.ndarray,
                    group: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Screen rectangles and nearest depths of instanced copies of one object.

    points  (J, 3) points of the object in its own frame: its nearest point is one of them, and
            its screen rectangle is theirs (the cards' corners)
    rows    (N, >=6) instance rows: x, y, z, scale, cos yaw, sin yaw (client.scene.Frame)
    view_proj (4, 4) world -> clip
    group   the points in runs of this many, each its own object (a card's 4 corners); default all

    Returns (extent (N, G, 4) NDC x0, x1, y0, y1; nearest (N, G) window depth), G = J / group
    (squeezed to (N, 4), (N,) when ``group`` is None); NaN where a point is not in front of the eye.
    """
    # float32: a frame's plants times their cards' corners are 10^5 points, and a pixel of 1024
    # is 2 10^-3 in NDC, far above float32's rounding
    points = np.asarray(points, np.float32).reshape(-1, 3)
    rows = np.asarray(rows, np.float32)
    if rows.ndim != 2 or rows.shape[1] < 6:
        raise ValueError(f"instance rows must be (N, >=6), got {rows.shape}")
    g = len(points) if group is None else int(group)
    if g < 1 or len(points) % g:
        raise ValueError(f"group {group!r} must divide the {len(points)} points")
    n = len(rows)
    m = np.asarray(view_proj, np.float32)
    if n == 0 or len(points) == 0:
        k = len(points) // g if g else 0
        e, d = np.full((n, k, 4), np.nan), np.full((n, k), np.nan)
        return (e[:, 0], d[:, 0]) if group is None and k else (e, d)
    # the yaw of billboard.vert, R p = c (px, 0, pz) + s (pz, 0, -px) + (0, py, 0), is linear in
    # (c, s): three (J, 4) images of the points, then one multiply-add per instance
    px, py, pz = points.T
    zero = np.zeros_like(px)
    linear = np.concatenate([m[:, :3], np.zeros((4, 1), m.dtype)], axis=1)   # the matrix without its offset
    a = transform(np.stack([px, zero, pz], axis=1), linear)
    b = transform(np.stack([pz, zero, -px], axis=1), linear)
    c = transform(np.stack([zero, py, zero], axis=1), linear)
    base = transform(rows[:, :3], m)
    s, cos, sin = rows[:, 3, None, None], rows[:, 4, None, None], rows[:, 5, None, None]
    clip = s * (cos * a[None] + sin * b[None] + c[None]) + base[:, None, :]
    extent, nearest = _rect_and_depth(clip.reshape(n, -1, g, 4))
    return (extent[:, 0], nearest[:, 0]) if group is None else (extent, nearest)
