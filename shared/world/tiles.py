"""Which ground tiles to draw, at which level of detail, for one camera.

The paper's LOD section crossfades each plant from full geometry (close up) to its
billboard cloud (far off) by lowering the billboards' alpha-test value in tenth steps.
A landscape needs two more steps beyond that: tiles whose plants are merged into one
draw call (FAR) and tiles baked into slices (HORIZON). This module only picks tiles and
their classes; the per-plant crossfade inside the NEAR band happens on the client.

Ground plane (x, z) in metres, Y up. A level-L tile ``TileKey(L, x, z)`` covers
2**L x 2**L base tiles: x in [x * tile_size * 2**L, (x + 1) * tile_size * 2**L), z alike.

Distances are 3D distances from the eye to a tile's box: its footprint clipped to the
world extent, times ``LodConfig.height_range`` in y (a conservative range for terrain and
plants). The screen-space error follows the 3D Tiles spec: a tile of geometric error e
(metres) at distance d covers ``e * viewport_h / (2 d tan(fov_y / 2))`` pixels; a tile is
refined into its 4 children while that exceeds ``sse_threshold``.
"""
from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Iterator, NamedTuple

import numpy as np

from shared.wire.messages import MAX_COORD, CameraView, as_index, as_positive

MAX_LEVEL = 16
INDEX_LIMIT = 2**31  # a level-L index lies in [-(2**31 >> L), 2**31 >> L), so a key packs into 64 bits
MAX_CANDIDATES = 1_000_000  # tiles examined per quadtree level before we call the settings absurd


class Lod(IntEnum):
    """LOD classes, ordered by distance: NEAR < MIDDLE < FAR < HORIZON."""

    NEAR = 0  # full geometry (crossfading to billboards inside the band)
    MIDDLE = 1  # per-plant billboard clouds
    FAR = 2  # one merged draw call of all plants' coarse clouds per tile
    HORIZON = 3  # per-tile baked slices


NEAR, MIDDLE, FAR, HORIZON = Lod
KIND_OF = {NEAR: "instances", MIDDLE: "instances", FAR: "far", HORIZON: "horizon"}  # streamed payload per class
_LODS = tuple(Lod)


class TileKey(namedtuple("_TileKey", "level x z")):
    """Quadtree key (level, x, z): hashable, ordered as a tuple (level first).

    Valid keys have 0 <= level <= MAX_LEVEL and x, z in [-(2**31 >> level), 2**31 >> level).
    """

    __slots__ = ()

    def __new__(cls, level, x, z):
        level, x, z = as_index("level", level), as_index("x", x), as_index("z", z)
        if not 0 <= level <= MAX_LEVEL:
            raise ValueError(f"level {level} outside [0, {MAX_LEVEL}]")
        lim = INDEX_LIMIT >> level
        for name, v in (("x", x), ("z", z)):
            if not -lim <= v < lim:
                raise ValueError(f"{name} = {v} outside [{-lim}, {lim}) at level {level}")
        return super().__new__(cls, level, x, z)

    def parent(self) -> TileKey:
        if self.level == MAX_LEVEL:
            raise ValueError(f"level {self.level} is MAX_LEVEL: no parent")
        return TileKey._make((self.level + 1, self.x >> 1, self.z >> 1))  # floor halving, also < 0

    def children(self) -> list[TileKey]:
        """The 4 level-1 sub-tiles, x fastest."""
        if self.level == 0:
            raise ValueError("level 0 tiles have no children")
        l, x, z = self.level - 1, 2 * self.x, 2 * self.z
        return [TileKey._make((l, x + i, z + j)) for j in (0, 1) for i in (0, 1)]

    def bounds(self, tile_size: float) -> tuple[float, float, float, float]:
        """(x0, z0, x1, z1) in metres, half-open [x0, x1) x [z0, z1)."""
        s = as_positive("tile_size", tile_size) * 2.0**self.level
        return (self.x * s, self.z * s, (self.x + 1) * s, (self.z + 1) * s)

    def contains(self, other: TileKey) -> bool:
        """True if ``other`` is this tile or one of its descendants."""
        shift = self.level - other.level
        return shift >= 0 and other.x >> shift == self.x and other.z >> shift == self.z

    def base_tiles(self) -> Iterator[TileKey]:
        """The 4**level level-0 tiles inside, row by row (lazily: that can be many)."""
        n = 1 << self.level
        return (TileKey._make((0, self.x * n + i, self.z * n + j)) for j in range(n) for i in range(n))


@dataclass(frozen=True)
class LodConfig:
    """LOD thresholds. Distances in metres, errors in metres, threshold in pixels.

    Geometric errors: NEAR 0 (the geometry itself); MIDDLE ``middle_error`` (billboard
    clouds, ~0.05 x a 5 m plant); FAR ``far_error * 2**level`` (merged coarse clouds; a
    coarser tile holds 4x the plants in one draw call, so its clouds are coarser in
    proportion to its side); HORIZON ``horizon_error_ratio * side`` (slices baked at a
    fixed resolution per tile), never below FAR's at the same level.

    Distance caps make the transition explicit: level-0 tiles whose closest point is
    within ``near_distance + band`` are NEAR (plants crossfade inside the band), other
    level-0 tiles within ``middle_distance`` MIDDLE, then FAR to ``far_distance`` and
    HORIZON to ``horizon_distance`` (or the camera's far plane). A tile keeps its previous
    class until its distance passes a boundary b by more than ``hysteresis * b``.
    """

    sse_threshold: float = 2.0
    middle_error: float = 0.25
    far_error: float = 0.5
    horizon_error_ratio: float = 0.01
    near_distance: float = 30.0
    band: float = 15.0
    middle_distance: float = 45.0
    far_distance: float = 600.0
    horizon_distance: float = 3000.0
    hysteresis: float = 0.1
    height_range: tuple[float, float] = (-100.0, 200.0)
    frustum_cull: bool = True
    # Per plant, inside NEAR and MIDDLE tiles (the client's crossfade; the server sends these in
    # its welcome): geometry up to ``plant_near`` metres (less for small plants), the band of
    # ``plant_band_ratio * plant_near`` beyond it, then the billboard cloud of the chain level its
    # projected height calls for: level i gives way to level i + 1 below ``cloud_switch_px[i]``
    # pixels, crossfading over a factor (1 + cloud_fade) either side; no plant is drawn below
    # ``min_pixels``. On llvmpipe a 63-quad cloud rasterises 11-12 fragments per covered pixel,
    # a 15-quad one about 6, a 6-quad one about 4 (bench/frame_budget.py; docs/results.md).
    # With ``cloud_fade_s`` > 0 the crossfade is in time, not in size: a plant keeps its level
    # until its height leaves it by the factor (1 + cloud_fade), then fades to the next over
    # ``cloud_fade_s`` seconds (shared.render.crossfade.timed_cloud_levels), so a still camera
    # draws every plant once. By size, 56 % of forest-1000's 16-billboard plants in a frame were
    # drawn twice, each at a dithered share that costs nearly a whole one: on a still camera its
    # frames ran 1.04 to 1.29x faster in time than by size (small-forest-300 1.07 to 1.31x; in
    # flight at 1 m a frame 0.95 to 1.21x; docs/results.md). 0: by size.
    plant_near: float = 12.0
    plant_band_ratio: float = 0.5
    cloud_switch_px: tuple[float, ...] = (400.0, 200.0, 60.0)
    cloud_fade: float = 0.12
    cloud_fade_s: float = 0.4
    min_pixels: float = 10.0
    # Slices (HORIZON) replace merged far tiles where a level-0 slice texel, tile_size /
    # horizon_texels metres, covers no more than ``slice_texel_px`` pixels: the FAR|HORIZON
    # boundary follows the camera's focal length in pixels (see far_boundary), between
    # middle_distance and far_distance. Across a band of ``slice_fade`` x that distance both are
    # drawn, crossfading. Per-plant clouds stack every crown's cards along the ray (forest-1000:
    # 110 fragments a pixel for its 45-150 m ring), slices a few quads a tile; and since each of
    # the slices' two sets (x and z slabs) shows by how squarely it faces the eye
    # (shared.render.passes.billboards.SLICE_SET_POWER), they hold up much nearer than when
    # both sets were drawn whole (slabs seen edge-on streaked, every plant showed twice). So
    # the near tiles end at 45 m with no MIDDLE ring beyond (middle_distance = near_distance +
    # band, its lowest), and slices start where a slice texel covers 5 pixels: 52 m at 1024 x
    # 768, 73 m at 1920 x 1080, 50 m (the clamp) at 640 x 480. A base tile the band meets comes
    # as its plants and its slices, each fading by its own distance (Selection.sliced). Against
    # slices from 90 m with the middle ring to 75 m (2.9 px a texel, both sets drawn), on
    # bench/frame_budget.py's paths: median fragments a pixel 22.3 -> 11.5 (mixed-300) and
    # 152 -> 88 (forest-1000), frame rate 1.45x and 1.3x at 1024 x 768, SSIM against the
    # geometry -0.003 and +0.003; but the walk under small-forest-300's canopy, where near
    # slices are seen through the trunks, runs 0.89x (0.73x at 640 x 480), SSIM -0.003
    # (docs/results.md, "Slices from 50 m").
    horizon_texels: int = 128
    slice_texel_px: float = 5.0
    slice_fade: float = 0.2
    # With ``slice_fade_s`` > 0 the client cuts plants from slices in time, not over the band: a
    # sphere of the boundary's radius about a centre that follows the eye in steps of a quarter of
    # the band, the shell between two such spheres crossfading over at most ``slice_fade_s``
    # seconds (shared.render.slice_cut). A still camera draws each point once, as plant or as
    # slice; by distance every plant in the band was drawn whole beside its slices. The server
    # still streams both across the whole band (which holds both centres). 0 (or no band): by distance.
    slice_fade_s: float = 0.4
    # Canopy surfaces (the client's, shared/render/surface.py): seen from above, a tile's crowns
    # become one opaque height field with the colour, normal and visibility of their top, baked
    # at ``surface_texels`` texels a side. A plant (or a fragment of the surface) gives way from
    # plant to surface beyond the distance where such a texel covers ``surface_texel_px`` pixels
    # (surface_distance) over a band of ``surface_fade`` x that distance, and only where the eye
    # looks down on its crown top by more than ``surface_dip`` degrees (a ramp, lo to hi): across
    # the canopy at a grazing angle a height field shows as a draped sheet with the crowns'
    # spikes smoothed away, so skylines and views from under the canopy keep their plants.
    # Stacked crowns cost 100 to 250 fragments a pixel across a forest's canopy; the surface
    # costs one or two.
    # The cloud chain level (finest 0) a surface is baked from: the coarsest level's crossed
    # vertical quads all but vanish seen from above (the dark stands of forest-1000's spruce
    # went missing), the 16-quad level's planes lie every way.
    surface_level: int = 1
    surface_texels: int = 256
    surface_texel_px: float = 3.0
    surface_fade: float = 0.25
    surface_dip: tuple[float, float] = (10.0, 16.0)

    def __post_init__(self):
        object.__setattr__(self, "height_range", tuple(float(h) for h in self.height_range))
        object.__setattr__(self, "surface_dip", tuple(float(h) for h in self.surface_dip))
        for name in ("sse_threshold", "middle_error", "far_error", "horizon_error_ratio",
                     "near_distance", "middle_distance", "far_distance", "horizon_distance",
                     "plant_near", "plant_band_ratio", "min_pixels", "slice_texel_px", "surface_texel_px"):
            as_positive(name, getattr(self, name))
        if not 0 < self.cloud_fade < 1:
            raise ValueError(f"cloud_fade {self.cloud_fade!r} must be in (0, 1)")
        if not (math.isfinite(self.cloud_fade_s) and 0 <= self.cloud_fade_s <= 10):
            raise ValueError(f"cloud_fade_s {self.cloud_fade_s!r} must be in [0, 10] seconds")
        object.__setattr__(self, "cloud_switch_px", tuple(float(h) for h in self.cloud_switch_px))
        s = self.cloud_switch_px
        if any(not (math.isfinite(v) and v > 0) for v in s) or any(a * (1 + self.cloud_fade) >= b / (1 + self.cloud_fade)
                                                                  for a, b in zip(s[1:], s[:-1])):
            raise ValueError(f"cloud_switch_px {s!r} must be positive, decreasing and apart by more than "
                             f"their fade bands (factor {(1 + self.cloud_fade) ** 2:.2f})")
        if not isinstance(self.horizon_texels, int) or not 8 <= self.horizon_texels <= 4096:
            raise ValueError(f"horizon_texels {self.horizon_texels!r} must be an int in 8..4096")
        if not 0 <= self.slice_fade < 1:
            raise ValueError(f"slice_fade {self.slice_fade!r} must be in [0, 1)")
        if not (math.isfinite(self.slice_fade_s) and 0 <= self.slice_fade_s <= 10):
            raise ValueError(f"slice_fade_s {self.slice_fade_s!r} must be in [0, 10] seconds")
        if not isinstance(self.surface_level, int) or self.surface_level < 0:
            raise ValueError(f"surface_level {self.surface_level!r} must be an int >= 0")
        if not isinstance(self.surface_texels, int) or not 16 <= self.surface_texels <= 2048:
            raise ValueError(f"surface_texels {self.surface_texels!r} must be an int in 16..2048")
        if not 0 < self.surface_fade < 1:
            raise ValueError(f"surface_fade {self.surface_fade!r} must be in (0, 1)")
        if len(self.surface_dip) != 2 or not 0 <= self.surface_dip[0] < self.surface_dip[1] <= 90:
            raise ValueError(f"surface_dip {self.surface_dip!r} must be (lo, hi) degrees, 0 <= lo < hi <= 90")
        if self.plant_near * (1 + self.plant_band_ratio) > self.near_distance + self.band:
            raise ValueError(f"plant_near {self.plant_near} with its band ({self.plant_band_ratio} x) must end "
                             f"inside the NEAR tiles (near_distance + band = {self.near_distance + self.band})")
        if not (math.isfinite(self.band) and self.band >= 0):
            raise ValueError(f"band must be finite and >= 0, got {self.band!r}")
        if not (self.near_distance + self.band <= self.middle_distance <= self.far_distance
                <= self.horizon_distance):
            raise ValueError(f"need near_distance + band <= middle_distance <= far_distance <= horizon_distance, "
                             f"got {self.near_distance} + {self.band}, {self.middle_distance}, {self.far_distance}, "
                             f"{self.horizon_distance}")
        if not 0 <= self.hysteresis < 0.5:
            raise ValueError(f"hysteresis {self.hysteresis!r} must be in [0, 0.5)")
        lo, hi = self.height_range
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"height_range {self.height_range!r} must be finite (lo, hi), lo < hi")

    def to_dict(self) -> dict:
        """Plain data for the welcome message (msgpack, JSON)."""
        return {f: (list(v) if isinstance(v, tuple) else v) for f, v in self.__dict__.items()}

    @classmethod
    def from_dict(cls, d: dict) -> "LodConfig":
        """Inverse of :meth:`to_dict`; unknown keys are a ValueError that names them."""
        if not isinstance(d, dict):
            raise ValueError(f"LOD config must be a mapping, got {type(d).__name__}")
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown LOD config fields: {sorted(unknown)}")
        return cls(**d)

    @property
    def boundaries(self) -> tuple[float, float, float]:
        """Distances between NEAR|MIDDLE, MIDDLE|FAR and the largest FAR|HORIZON (far_distance)."""
        return (self.near_distance + self.band, self.middle_distance, self.far_distance)

    def far_boundary(self, focal_px: float, tile_size: float) -> float:
        """FAR|HORIZON distance for a camera of ``focal_px`` pixels per metre at 1 m.

        A level-0 slice texel (tile_size / horizon_texels metres) covers ``slice_texel_px`` pixels
        at texel * focal_px / slice_texel_px metres; nearer, it would cover more. Clamped to
        [middle_distance / (1 - slice_fade / 2), far_distance]: the crossfade band (slice_fade x
        the boundary) begins no nearer than the middle ring's end, so what gives way to slices is
        always a far tile fading out, never a middle tile's plants switched off at once.
        """
        d = (as_positive("tile_size", tile_size) / self.horizon_texels * as_positive("focal_px", focal_px)
             / self.slice_texel_px)
        return float(min(max(d, self.middle_distance / (1 - self.slice_fade / 2)), self.far_distance))

    def boundaries_for(self, focal_px: float, tile_size: float) -> tuple[float, float, float]:
        """:attr:`boundaries` with the FAR|HORIZON boundary of this camera (:meth:`far_boundary`)."""
        return (self.near_distance + self.band, self.middle_distance, self.far_boundary(focal_px, tile_size))

    def slice_band(self, focal_px: float, tile_size: float) -> tuple[float, float]:
        """Start and end (m) of the crossfade to slices: ``slice_fade`` x :meth:`far_boundary`, centred on it."""
        b = self.far_boundary(focal_px, tile_size)
        return (b * (1 - self.slice_fade / 2), b * (1 + self.slice_fade / 2))

    def slice_fade_t(self, distance, focal_px: float, tile_size: float):
        """(N,) crossfade of far tiles to slices: 0 far tile only, 1 slices only (arrays broadcast)."""
        lo, hi = self.slice_band(focal_px, tile_size)
        if hi <= lo:
            return (np.asarray(distance, np.float64) > lo).astype(np.float64)
        return np.clip((np.asarray(distance, np.float64) - lo) / (hi - lo), 0.0, 1.0)

    def surface_distance(self, focal_px: float, tile_size: float) -> float:
        """Where a canopy surface texel (tile_size / surface_texels m) covers ``surface_texel_px`` pixels,
        clamped to [near_distance + band, far_distance]: the start of the surface's fade band."""
        d = (as_positive("tile_size", tile_size) / self.surface_texels * as_positive("focal_px", focal_px)
             / self.surface_texel_px)
        return float(min(max(d, self.near_distance + self.band), self.far_distance))

    def surface_fade_t(self, distance, drop, focal_px: float, tile_size: float):
        """(N,) share of canopy surface, 0 plants only .. 1 surface only (arrays broadcast).

        ``distance``: metres from the eye to the crown top (or the surface's point); ``drop``: how
        far that point lies below the eye (m). Both ramps must be up: the distance's beyond
        :meth:`surface_distance` and the dip's (the angle the eye looks down at the point) over
        ``surface_dip``.
        """
        b = self.surface_distance(focal_px, tile_size)
        d = np.asarray(distance, np.float64)
        t_d = np.clip((d - b) / (self.surface_fade * b), 0.0, 1.0)
        dip = np.degrees(np.arcsin(np.clip(np.asarray(drop, np.float64) / np.maximum(d, 1e-6), -1.0, 1.0)))
        lo, hi = self.surface_dip
        return np.minimum(t_d, np.clip((dip - lo) / (hi - lo), 0.0, 1.0))

    def surface_ramp(self, focal_px: float, tile_size: float) -> tuple[float, float, float, float]:
        """The ramps of :meth:`surface_fade_t` for a shader: start and width (m), dip lo and hi (degrees)."""
        b = self.surface_distance(focal_px, tile_size)
        return (b, self.surface_fade * b, *self.surface_dip)

    def geometric_error(self, lod, level, tile_size: float):
        """Geometric error in metres of class(es) ``lod`` at ``level``; broadcasts like numpy."""
        far = self.far_error * 2.0 ** np.asarray(level, dtype=np.float64)
        horizon = np.maximum(far, self.horizon_error_ratio * tile_size * 2.0 ** np.asarray(level))
        e = np.choose(np.asarray(lod, dtype=np.int64), [0.0 * far, self.middle_error + 0.0 * far, far, horizon])
        return float(e) if e.ndim == 0 else e


def screen_space_error(geometric_error, distance, camera: CameraView):
    """Pixels covered by ``geometric_error`` metres at ``distance`` metres (arrays broadcast)."""
    return np.asarray(geometric_error) * camera.focal_px / np.maximum(distance, 1e-6)


@dataclass(frozen=True, eq=False)
class Selection:
    """``tiles``: [(TileKey, Lod, distance m)] nearest first; ``classes``: {TileKey: Lod};
    ``fades``: the FAR/HORIZON tiles inside the slice crossfade band, with their fade.

    Pass it back as ``previous`` next frame: it also remembers which tiles were refined.
    """

    tiles: list
    classes: dict
    tile_size: float
    fades: dict = field(default_factory=dict)  # TileKey -> slice crossfade in (0, 1): send far and horizon
    _refined: frozenset = field(default_factory=frozenset, repr=False)  # (level, x, z) of the tiles split
    sliced: frozenset = frozenset()  # base tiles that meet the slice band: send their plants and slices

    def streamed(self) -> list[tuple]:
        """[(TileKey, Lod, kind, distance)] nearest first: what a client must hold for this view.

        The payload kind follows the class (:data:`KIND_OF`); a base tile that meets the slice
        crossfade band (:attr:`sliced`) is listed as its plants and its slices, whatever its
        class (the client fades each plant out and each slice fragment in by its own distance);
        a coarser tile inside the band as its far tile and its slices.
        """
        out = []
        for key, lod, d in self.tiles:
            if key in self.sliced:
                out += [(key, lod, "instances", d), (key, lod, "horizon", d)]
            elif key in self.fades:
                out += [(key, lod, "far", d), (key, lod, "horizon", d)]
            else:
                out.append((key, lod, KIND_OF[lod], d))
        return out

    def counts(self) -> dict[Lod, int]:
        return {lod: n for lod, n in zip(Lod, np.bincount(list(self.classes.values()), minlength=4).tolist())}


def _classify(d: np.ndarray, level: np.ndarray, bounds, h: float, prev: np.ndarray | None = None) -> np.ndarray:
    """(N,) classes of tiles at distances d (N,) and levels (N,); prev (N,) previous classes or -1 (unknown)."""
    # row p + 1: the boundaries for a tile of previous class p; they move away from it, so that
    # leaving it takes an extra h * b (row 0, no previous class: the boundaries themselves)
    rows = np.array([bounds] + [[b * (1 + h) if p <= k else b * (1 - h) for k, b in enumerate(bounds)]
                                for p in _LODS])
    cls = (d[:, None] > rows[0 if prev is None else prev + 1]).sum(axis=1)
    return np.where(level > 0, np.maximum(cls, FAR), cls)  # only base tiles hold plants


def _cover(lo: float, hi: float, side: float) -> range:
    """Indices of the half-open tiles of ``side`` metres meeting [lo, hi)."""
    return range(math.floor(lo / side), math.ceil(hi / side)) if lo < hi else range(0)


def _extent(extent):
    if extent is None:
        return None
    e = np.asarray(extent, dtype=np.float64)
    if e.shape != (4,) or not np.all(np.isfinite(e)) or not (e[0] < e[2] and e[1] < e[3]):
        raise ValueError(f"extent {extent!r} must be finite (x0, z0, x1, z1) with x0 < x1, z0 < z1")
    return e


_CHILD_X, _CHILD_Z = np.array([0, 1, 0, 1]), np.array([0, 0, 1, 1])


def _children(L: np.ndarray, X: np.ndarray, Z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(4N,) level, x, z of the 4 children of each tile (L, X, Z) (N,), x fastest."""
    return np.repeat(L - 1, 4), (2 * X[:, None] + _CHILD_X).ravel(), (2 * Z[:, None] + _CHILD_Z).ravel()


class _Walk(NamedTuple):
    """What every pass of one select_tiles call shares, worked out once."""

    camera: CameraView
    tile_size: float
    radius: float
    eye_xz: np.ndarray  # (2, 1)
    dy: float  # vertical distance from the eye to height_range
    clip: tuple | None  # (4, 1) lowest and highest x0 z0 x1 z1 inside the extent
    reach: tuple | None  # per frustum side plane (4, 1): factors of the box centre x, z and half sides x, z; the rest
    near: float
    forced: float  # level 0 within this distance
    far_bound: float  # FAR|HORIZON
    errors: np.ndarray  # (2, top + 1) geometric error of FAR (row 0) and HORIZON tiles per level
    thresholds: tuple  # sse_threshold for a tile new to the walk, one split last frame, a leaf last frame
    previous: Selection | None


def _measure(L, X, Z, w: _Walk):
    """(N,) distances of the tiles (L, X, Z) (N,), of any levels, and (N,) whether to keep them.

    Element by element (no matrix products, whose rounding depends on how many rows share a
    call), so a tile's answer does not depend on which other tiles are measured with it.
    """
    box = np.array([X, Z, X + 1, Z + 1]) * np.ldexp(w.tile_size, L)  # (4, N) x0 z0 x1 z1
    if w.clip is not None:  # measure only the part of a tile that is in the world
        np.minimum(np.maximum(box, w.clip[0], out=box), w.clip[1], out=box)
    lo, hi = box[:2], box[2:]
    dxz = np.maximum(np.maximum(lo - w.eye_xz, w.eye_xz - hi), 0.0)
    d = np.hypot(np.hypot(dxz[0], dxz[1]), w.dy)
    keep = (d <= w.radius) & (hi[0] > lo[0]) & (hi[1] > lo[1])
    if w.reach is not None:  # a box is out when all of it is behind one side plane
        (cx, cz, hx, hz, rest), c, half = w.reach, (lo + hi) / 2 - w.eye_xz, (hi - lo) / 2
        reach = cx * c[0] + cz * c[1] + hx * half[0] + hz * half[1] + rest  # (4, N) max over the box's corners
        keep &= (d <= w.near) | (reach.min(axis=0) >= 0)
    return d, keep


def _visit(L, X, Z, w: _Walk):
    """Measure the candidate tiles (L, X, Z) (N,), of any levels: (N,) distances, (N,) kept, and
    (N,) split: the kept tiles above level 0 that are refined (the other kept tiles are leaves)."""
    d, keep = _measure(L, X, Z, w)
    split = np.zeros(len(d), bool)
    i = np.flatnonzero(keep & (L > 0))
    di, li = d[i], L[i]
    error = np.where(di > w.far_bound, w.errors[1][li], w.errors[0][li])  # above level 0: FAR or HORIZON
    threshold = w.thresholds[0]
    if w.previous is not None:  # a tile split last frame merges only below t / (1 + h), a leaf splits above t * (1 + h)
        new, was_split, was_leaf = w.thresholds
        ref, held = w.previous._refined, w.previous.classes
        threshold = np.array([was_split if k in ref else was_leaf if k in held else new
                              for k in zip(li.tolist(), X[i].tolist(), Z[i].tolist())], np.float64)
    split[i] = (di < w.forced) | (screen_space_error(error, di, w.camera) > threshold)
    return d, keep, split


def _keys(L, X, Z, mask) -> list[tuple]:
    """[(level, x, z)] of the tiles where ``mask`` (N,)."""
    return list(zip(L[mask].tolist(), X[mask].tolist(), Z[mask].tolist()))


def select_tiles(camera: CameraView, tile_size: float, extent=None, config: LodConfig = LodConfig(),
                 previous: Selection | None = None) -> Selection:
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

    The quadtree is walked breadth first, one numpy pass per level, except that a pass
    also guesses that the tiles ``previous`` split below its level split again, and measures
    their children with it: while the quadtree holds, as it does from one frame to the next,
    one pass measures every level. Where the guess fails (a tile splits or merges), the walk
    goes on from the highest level that differs, guessing again below it. The result is the
    level-by-level walk's either way; only the number of numpy calls changes.
    """
    if not isinstance(camera, CameraView):
        raise ValueError(f"camera must be a CameraView, got {type(camera).__name__}")
    if not isinstance(config, LodConfig):
        raise ValueError(f"config must be a LodConfig, got {type(config).__name__}")
    ts = as_positive("tile_size", tile_size, 1e6)
    if ts * INDEX_LIMIT < 4 * MAX_COORD:  # indices anywhere the camera can see must fit INDEX_LIMIT
        raise ValueError(f"tile_size {tile_size!r} too small: below {4 * MAX_COORD / INDEX_LIMIT:.3g} m")
    ext, h = _extent(extent), config.hysteresis
    if previous is not None and (not isinstance(previous, Selection) or previous.tile_size != ts):
        raise ValueError(f"previous must be a Selection made with tile_size {ts}, got {previous!r}")
    bounds = config.boundaries_for(camera.focal_px, ts)
    band = config.slice_band(camera.focal_px, ts)
    # base tiles (which hold plants) reach past the slice band, so that it fades plant by plant
    forced = max(config.middle_distance, band[1]) * (1 + h)
    if math.pi * (forced + 1.5 * ts) ** 2 / ts**2 > MAX_CANDIDATES:
        raise ValueError(f"tile_size {tile_size!r} too small for middle_distance {config.middle_distance}")
    eye, radius = camera.position, min(config.horizon_distance, camera.far)
    top = min(MAX_LEVEL, max(0, math.ceil(math.log2(2 * radius / ts))))  # at most 2 x 2 roots span the disc
    (ex, ey, ez), (y0, y1) = eye.tolist(), config.height_range
    lo, hi = [ex - radius, ez - radius], [ex + radius, ez + radius]
    if ext is not None:
        lo, hi = [max(lo[0], ext[0]), max(lo[1], ext[1])], [min(hi[0], ext[2]), min(hi[1], ext[3])]
    xs, zs = (_cover(lo[i], hi[i], ts * 2.0**top) for i in (0, 1))
    X, Z = np.array([x for _ in zs for x in xs], np.int64), np.array([z for z in zs for _ in xs], np.int64)
    reach = None
    if config.frustum_cull:  # the farthest corner along each side plane's normal: centre + half sides, in x, y, z
        p = camera.frustum_planes()[:, :, None]  # (4, 3, 1)
        a = np.abs(p)
        reach = (p[:, 0], p[:, 2], a[:, 0], a[:, 2], p[:, 1] * ((y0 + y1) / 2 - ey) + a[:, 1] * ((y1 - y0) / 2))
    thresholds = (config.sse_threshold, config.sse_threshold / (1 + h), config.sse_threshold * (1 + h))
    w = _Walk(camera, ts, radius, eye[[0, 2], None], max(y0 - ey, ey - y1, 0.0),
              None if ext is None else (ext[[0, 1, 0, 1], None], ext[[2, 3, 2, 3], None]), reach,
              config.near_distance, forced, bounds[2],
              config.geometric_error(np.array([[FAR], [HORIZON]]), np.arange(top + 1), ts), thresholds, previous)
    ref = previous._refined if previous is not None else frozenset()
    G = np.array(list(ref), np.int64).reshape(-1, 3)  # the tiles split last frame
    found, refined, level = [], set(), top  # leaves (L, X, Z, D); tiles split; the level of the candidates X, Z
    while True:
        if X.size > MAX_CANDIDATES:
            raise ValueError(f"config {config!r} asks for over {MAX_CANDIDATES} tiles at level {level}")
        L = np.full(X.size, level)
        g = G[G[:, 0] <= level]  # guess: at this level and below, the tiles split last frame split again
        if not len(g) or X.size + 4 * len(g) > MAX_CANDIDATES:
            g = G[:0]
        guess = set(map(tuple, g.tolist()))
        L, X, Z = (np.concatenate(v) for v in zip((L, X, Z), _children(g[:, 0], g[:, 1], g[:, 2])))
        d, keep, split = _visit(L, X, Z, w)
        split_keys = _keys(L, X, Z, split)
        # the candidates are right down to the highest level where the splits differ from the guess,
        # and at that level too: the walk goes on from there
        right = max((k[0] for k in guess.symmetric_difference(split_keys)), default=0)
        leaf = (L >= right) & keep & ~split
        found.append((L[leaf], X[leaf], Z[leaf], d[leaf]))
        refined.update(k for k in split_keys if k[0] >= right)
        nxt = split & (L == right)
        if not nxt.any():
            break
        L, X, Z = _children(L[nxt], X[nxt], Z[nxt])
        level = right - 1
    L, X, Z, D = (np.concatenate([f[i] for f in found]) for i in range(4))
    prev = None
    if previous is not None:  # previous class of the same key, -1 for keys new this frame
        prev = np.array([previous.classes.get(k, -1) for k in zip(L.tolist(), X.tolist(), Z.tolist())], np.int64)
    C = _classify(D, L, bounds, h, prev)
    order = np.lexsort((Z, X, L, D))  # nearest first; ties by key so the order is deterministic
    L, X, Z, D, C = L[order], X[order], Z[order], D[order], C[order]
    keys = [TileKey._make(k) for k in zip(L.tolist(), X.tolist(), Z.tolist())]
    lods = [_LODS[c] for c in C.tolist()]
    # a base tile meets the band when its nearest point is before the band's end and its farthest
    # beyond its start (farthest: the box's far corner, at the same height offset as its nearest point)
    side = np.ldexp(ts, L)
    fx = np.maximum(np.abs(X * side - w.eye_xz[0]), np.abs((X + 1) * side - w.eye_xz[0]))
    fz = np.maximum(np.abs(Z * side - w.eye_xz[1]), np.abs((Z + 1) * side - w.eye_xz[1]))
    far_point = np.hypot(np.hypot(fx, fz), w.dy)
    meets = (L == 0) & (D <= band[1]) & (far_point > band[0])
    sliced = frozenset(keys[i] for i in np.flatnonzero(meets).tolist())
    fade = config.slice_fade_t(D, camera.focal_px, ts)
    crossfade = np.flatnonzero((C >= FAR) & (fade > 0) & (fade < 1) & ~meets)
    fades = {keys[i]: float(fade[i]) for i in crossfade.tolist()}
    return Selection(list(zip(keys, lods, D.tolist())), dict(zip(keys, lods)), ts, fades, frozenset(refined),
                     sliced)
