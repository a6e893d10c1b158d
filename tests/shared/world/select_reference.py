"""select_tiles and CameraView.frustum_planes as they were before their speed-up (commit be33196),
kept only to prove that the faster ones give the same results (test_tiles_same.py)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from shared.wire.messages import MAX_COORD, CameraView, as_positive
from shared.world.tiles import (
    _LODS,
    FAR,
    INDEX_LIMIT,
    MAX_CANDIDATES,
    MAX_LEVEL,
    LodConfig,
    TileKey,
    screen_space_error,
)


def reference_frustum_planes(camera: CameraView) -> np.ndarray:
    """(4, 3) inward normals of the side planes through the eye (right, left, top, bottom)."""
    f = camera.direction
    s = np.cross(f, [0.0, 1.0, 0.0])
    if np.linalg.norm(s) < 1e-9:  # straight up/down: same fallback up as look_at
        s = np.cross(f, [0.0, 0.0, -1.0])
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    ty = math.tan(math.radians(camera.fov_y) / 2.0)
    tx = ty * camera.viewport[0] / camera.viewport[1]
    return np.stack([tx * f - s, tx * f + s, ty * f - u, ty * f + u])


@dataclass(frozen=True, eq=False)
class ReferenceSelection:
    """``tiles``: [(TileKey, Lod, distance m)] nearest first; ``classes``: {TileKey: Lod};
    ``fades``: the FAR/HORIZON tiles inside the slice crossfade band, with their fade.

    Pass it back as ``previous`` next frame: it also remembers which tiles were refined.
    """

    tiles: list
    classes: dict
    tile_size: float
    fades: dict = field(default_factory=dict)  # TileKey -> slice crossfade in (0, 1): send far and horizon
    _leaves: dict = field(default_factory=dict, repr=False)  # level -> (sorted codes (N,), classes (N,))
    _refined: dict = field(default_factory=dict, repr=False)  # level -> sorted codes (M,)
    sliced: frozenset = frozenset()  # base tiles that meet the slice band


def _codes(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """(N,) uint64 packing of int64 indices, valid by the INDEX_LIMIT bound."""
    return ((x + INDEX_LIMIT).astype(np.uint64) << np.uint64(32)) | (z + INDEX_LIMIT).astype(np.uint64)


def _member(codes: np.ndarray, table) -> np.ndarray:
    """(N,) whether each code is in the sorted (M,) table (searchsorted: tables are sorted anyway)."""
    if table is None or not len(table):
        return np.zeros(codes.shape, bool)
    return table[np.minimum(np.searchsorted(table, codes), len(table) - 1)] == codes


def _classify(d: np.ndarray, level, bounds, h: float, prev: np.ndarray | None = None) -> np.ndarray:
    """(N,) classes of tiles at distances d (N,); prev (N,) previous classes or -1 (unknown)."""
    b = np.broadcast_to(np.asarray(bounds, dtype=np.float64), (d.size, 3))
    if prev is not None:
        # the boundary moves away from the previous class: leaving it takes an extra h * b
        inner = prev[:, None] <= np.arange(3)[None, :]
        b = np.where(prev[:, None] < 0, b, np.where(inner, b * (1 + h), b * (1 - h)))
    cls = (d[:, None] > b).sum(axis=1)
    return np.where(np.asarray(level) > 0, np.maximum(cls, FAR), cls)  # only base tiles hold plants


def _cover(lo: float, hi: float, side: float) -> np.ndarray:
    """(N,) indices of the half-open tiles of ``side`` metres meeting [lo, hi)."""
    return np.arange(math.floor(lo / side), math.ceil(hi / side), dtype=np.int64) if lo < hi else np.zeros(0, int)


def _extent(extent):
    if extent is None:
        return None
    e = np.asarray(extent, dtype=np.float64)
    if e.shape != (4,) or not np.all(np.isfinite(e)) or not (e[0] < e[2] and e[1] < e[3]):
        raise ValueError(f"extent {extent!r} must be finite (x0, z0, x1, z1) with x0 < x1, z0 < z1")
    return e


def _measure(X, Z, side, ext, camera, config, radius, planes):
    """(N,) distances of the level tiles X, Z (N,) and (N,) whether to keep them."""
    (y0, y1), eye = config.height_range, camera.position
    box = np.stack([X * side, Z * side, (X + 1) * side, (Z + 1) * side], axis=1)  # (N, 4) x0 z0 x1 z1
    if ext is not None:  # measure only the part of a tile that is in the world
        box = np.clip(box, ext[[0, 1, 0, 1]], ext[[2, 3, 2, 3]])
    dx = np.maximum(np.maximum(box[:, 0] - eye[0], eye[0] - box[:, 2]), 0.0)
    dz = np.maximum(np.maximum(box[:, 1] - eye[2], eye[2] - box[:, 3]), 0.0)
    d = np.hypot(np.hypot(dx, dz), max(y0 - eye[1], eye[1] - y1, 0.0))
    keep = (d <= radius) & (box[:, 2] > box[:, 0]) & (box[:, 3] > box[:, 1])
    if planes is not None:  # a box is out when all of it is behind one side plane
        n = len(d)
        centre = np.stack([box[:, 0] + box[:, 2], np.full(n, y0 + y1), box[:, 1] + box[:, 3]], 1) / 2
        half = np.stack([box[:, 2] - box[:, 0], np.full(n, y1 - y0), box[:, 3] - box[:, 1]], 1) / 2
        reach = (centre - eye) @ planes.T + half @ np.abs(planes).T  # (N, 4) max over the box's corners
        keep &= (d <= config.near_distance) | ~np.any(reach < 0, axis=1)
    return d, keep


def reference_select_tiles(camera: CameraView, tile_size: float, extent=None, config: LodConfig = LodConfig(),
                 previous: ReferenceSelection | None = None) -> ReferenceSelection:
    """Tiles covering the visible ground without gaps or overlaps, each with its LOD class.

    Covered: every ground point of the extent (all of the plane if ``extent`` is None)
    whose column (x, z) x height_range lies within min(horizon_distance, camera.far) of
    the eye, except where the tile's box is entirely outside the view frustum. Tiles within
    ``near_distance`` are never culled: their plants cast shadows into view and must be
    resident when the camera turns. Level 0 is forced within middle_distance *
    (1 + hysteresis) so that a MIDDLE tile held by hysteresis is still a base tile. With
    ``previous``, a tile it kept whole splits only above sse_threshold * (1 + hysteresis)
    and one it split merges only below sse_threshold / (1 + hysteresis), so keys and
    classes hold while the camera jitters. The work is local to the camera (the far ring
    uses coarse levels): cost and tile count do not depend on where the camera is.
    """
    if not isinstance(camera, CameraView):
        raise ValueError(f"camera must be a CameraView, got {type(camera).__name__}")
    if not isinstance(config, LodConfig):
        raise ValueError(f"config must be a LodConfig, got {type(config).__name__}")
    ts = as_positive("tile_size", tile_size, 1e6)
    if ts * INDEX_LIMIT < 4 * MAX_COORD:  # indices anywhere the camera can see must fit INDEX_LIMIT
        raise ValueError(f"tile_size {tile_size!r} too small: below {4 * MAX_COORD / INDEX_LIMIT:.3g} m")
    ext, h = _extent(extent), config.hysteresis
    if previous is not None and (not isinstance(previous, ReferenceSelection) or previous.tile_size != ts):
        raise ValueError(f"previous must be a Selection made with tile_size {ts}, got {previous!r}")
    b = config.far_boundary(camera.focal_px, ts)
    band = (b * (1 - config.slice_fade / 2), b * (1 + config.slice_fade / 2))
    forced = max(config.middle_distance, band[1]) * (1 + h)
    if math.pi * (forced + 1.5 * ts) ** 2 / ts**2 > MAX_CANDIDATES:
        raise ValueError(f"tile_size {tile_size!r} too small for middle_distance {config.middle_distance}")
    eye, radius = camera.position, min(config.horizon_distance, camera.far)
    bounds = config.boundaries_for(camera.focal_px, ts)
    planes = reference_frustum_planes(camera) if config.frustum_cull else None
    top = min(MAX_LEVEL, max(0, math.ceil(math.log2(2 * radius / ts))))  # at most 2 x 2 roots span the disc
    lo, hi = eye[[0, 2]] - radius, eye[[0, 2]] + radius
    if ext is not None:
        lo, hi = np.maximum(lo, ext[:2]), np.minimum(hi, ext[2:])
    gx, gz = np.meshgrid(*(_cover(lo[i], hi[i], ts * 2.0**top) for i in (0, 1)))
    X, Z, found, refined = gx.ravel(), gz.ravel(), [], {}
    for level in range(top, -1, -1):  # breadth first: one numpy pass per level
        if X.size > MAX_CANDIDATES:
            raise ValueError(f"config {config!r} asks for over {MAX_CANDIDATES} tiles at level {level}")
        d, keep = _measure(X, Z, ts * 2.0**level, ext, camera, config, radius, planes)
        X, Z, d = X[keep], Z[keep], d[keep]
        if level == 0:
            found.append((0, X, Z, d))
            break
        error = config.geometric_error(_classify(d, level, bounds, h), level, ts)
        threshold = np.full(len(d), config.sse_threshold)
        if previous is not None:
            codes = _codes(X, Z)
            threshold[_member(codes, previous._refined.get(level))] /= 1 + h
            threshold[_member(codes, previous._leaves.get(level, (None,))[0])] *= 1 + h
        split = (d < forced) | (screen_space_error(error, d, camera) > threshold)
        found.append((level, X[~split], Z[~split], d[~split]))
        refined[level] = np.sort(_codes(X[split], Z[split]))
        X = (2 * X[split, None] + np.array([0, 1, 0, 1])).ravel()
        Z = (2 * Z[split, None] + np.array([0, 0, 1, 1])).ravel()
    L = np.concatenate([np.full(len(f[1]), f[0], np.int64) for f in found])
    X, Z, D = (np.concatenate([f[i] for f in found]) for i in (1, 2, 3))
    prev = None
    if previous is not None:  # previous class of the same key, -1 for keys new this frame
        prev, codes = np.full(len(D), -1, np.int64), _codes(X, Z)
        for lv, (table, cls) in previous._leaves.items():
            m = (L == lv) & _member(codes, table)
            prev[m] = cls[np.searchsorted(table, codes[m])]
    C = _classify(D, L, bounds, h, prev)
    order = np.lexsort((Z, X, L, D))  # nearest first; ties by key so the order is deterministic
    L, X, Z, D, C = L[order], X[order], Z[order], D[order], C[order]
    keys = [TileKey._make(k) for k in zip(L.tolist(), X.tolist(), Z.tolist())]
    lods = [_LODS[c] for c in C.tolist()]
    codes, leaves = _codes(X, Z), {}
    for lv in np.unique(L).tolist():  # sorted codes per level: next frame's lookups are searchsorted
        o = np.flatnonzero(L == lv)[np.argsort(codes[L == lv])]
        leaves[lv] = (codes[o], C[o])
    # base tiles that meet the slice band, one by one: nearest point before its end, farthest corner beyond its start
    sliced = set()
    dy = max(config.height_range[0] - eye[1], eye[1] - config.height_range[1], 0.0)
    for k, d in zip(keys, D.tolist()):
        if k.level != 0 or d > band[1]:
            continue
        corners = [(x * ts, z * ts) for x in (k.x, k.x + 1) for z in (k.z, k.z + 1)]
        far = max(math.hypot(math.hypot(cx - eye[0], cz - eye[2]), dy) for cx, cz in corners)
        if far > band[0]:
            sliced.add(k)
    fade = config.slice_fade_t(D, camera.focal_px, ts)
    crossfade = [i for i in np.flatnonzero((C >= FAR) & (fade > 0) & (fade < 1)).tolist() if keys[i] not in sliced]
    fades = {keys[i]: float(fade[i]) for i in crossfade}
    return ReferenceSelection(list(zip(keys, lods, D.tolist())), dict(zip(keys, lods)), ts, fades, leaves, refined,
                              frozenset(sliced))
