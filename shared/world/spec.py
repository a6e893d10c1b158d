"""World specification: everything the implicit forest is generated from.

A :class:`WorldSpec` is small, immutable data (seed, extent, terrain, one
:class:`SpeciesRule` per plant population). Server and client exchange only
this spec (or its :attr:`WorldSpec.id`); plant positions are recomputed from it
tile by tile (:mod:`shared.world.placement`), never stored.

Identity: ``id`` is the first 16 hex digits of the SHA-256 of the canonical
JSON (sorted keys, no whitespace, every real-valued field as a float, -0.0 as
0.0), so ``50`` and ``50.0`` give the same world and any field change gives a
new id.

Files: :func:`load_world` reads ``.json`` and ``.toml`` files with the keys of
:meth:`WorldSpec.to_dict`; in TOML leave ``extent`` out for an unbounded world
(TOML has no null) and write species as ``[[species]]`` tables. Example::

    name = "hill"
    seed = 7
    extent = [-100, -100, 100, 100]
    [terrain]
    amplitude = 10.0
    [[species]]
    species = "oak"
    density = 80          # plants per hectare
    min_distance = 4.0
    mask = {scale_m = 60, threshold = 0.5, invert = false}
"""
from __future__ import annotations

import hashlib
import json
import math
import numbers
import os
import tomllib
from dataclasses import dataclass, field, fields as dataclass_fields
from pathlib import Path

from shared.plant.species import PRESETS
from shared.wire.instances import MAX_ABS_COORD  # re-exported: the world's coordinate bound

__all__ = [
    "SpeciesRule",
    "TerrainSpec",
    "WorldSpec",
    "BUILTIN_WORLDS",
    "DEFAULT_WORLD",
    "MAX_ABS_COORD",
    "MAX_BASINS",
    "MAX_PACKING",
    "MAX_SPECIES",
    "CLEARING_MODES",
    "load_world",
]

# Highest normalised density (plants per m^2 * min_distance^2) that the
# priority dart throwing of shared.world.placement can reach (about 0.363).
MAX_PACKING = 0.36
# Species index takes 4 bits in the encoded instances.
MAX_SPECIES = 16
# Terrain basins are summed per height sample: a handful is plenty.
MAX_BASINS = 16
CLEARING_MODES = ("any", "outside", "forest", "edge", "inside")


def _err(owner: str, fld: str, value, why: str) -> ValueError:
    return ValueError(f"{owner}.{fld} = {value!r}: {why}")


def _real(owner, fld, v, lo=-math.inf, hi=math.inf, lo_open=False) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        raise _err(owner, fld, v, "must be a number")
    f = float(v) + 0.0  # +0.0 turns -0.0 into 0.0 for the canonical id
    if not math.isfinite(f):
        raise _err(owner, fld, v, "must be finite")
    if f < lo or (lo_open and f == lo) or f > hi:
        rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
        raise _err(owner, fld, v, f"must be in {rng}")
    return f


def _int(owner, fld, v, lo, hi) -> int:
    if isinstance(v, bool) or not isinstance(v, numbers.Integral):
        raise _err(owner, fld, v, "must be an integer")
    if not lo <= int(v) <= hi:
        raise _err(owner, fld, v, f"must be in [{lo}, {hi}]")
    return int(v)


def _pair(owner, fld, v, lo=-math.inf, hi=math.inf, lo_open=False) -> tuple[float, float]:
    if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 2:
        raise _err(owner, fld, v, "must be a (min, max) pair")
    a = _real(owner, f"{fld}[0]", v[0], lo, hi, lo_open)
    b = _real(owner, f"{fld}[1]", v[1], lo, hi, lo_open)
    if a > b:
        raise _err(owner, fld, v, "min must not exceed max")
    return a, b


def _set(obj, name, value):
    object.__setattr__(obj, name, value)


@dataclass(frozen=True)
class SpeciesRule:
    """One plant population of a world.

    species       preset name of :data:`shared.plant.species.PRESETS`
    density       expected plants per hectare of the species on its own: before
                  the mask, elevation, slope, extent and cross-species filters,
                  which only remove plants (so where they all pass the density
                  is exactly this)
    min_distance  metres between any two plants of this rule; also sets the
                  precedence between rules (larger first) and the cross-rule
                  distance (geometric mean), see :mod:`shared.world.placement`
    scale         (min, max) uniform size multiplier
    elevation     (min, max) terrain height in metres where the plant grows
    max_slope     steepest terrain in degrees where it grows
    mask          None, or (scale_m, threshold, invert): a fractal noise in
                  [0, 1] of wavelength ``scale_m`` (median about 0.5) that
                  depends only on the world seed and ``scale_m`` (rules with
                  the same scale share it, so ``invert`` makes complementary
                  stands); plants only where noise >= threshold (or < with
                  invert)
    moisture      (min, max) of the world's moisture field (about uniform in
                  [0, 1], see WorldSpec.moisture_scale) where it grows
    clearing      where it grows against the world's clearings: "any",
                  "outside" (never in a clearing), "forest" (outside and in
                  the edge band: shrubs fringing the clearings; both
                  anywhere in a world without clearings), "edge" (only
                  within the edge band around a clearing's border) or
                  "inside" (only in a clearing's core, beyond the band: meadows)
    """

    species: str
    density: float
    min_distance: float
    scale: tuple[float, float] = (0.8, 1.2)
    elevation: tuple[float, float] = (-10000.0, 10000.0)
    max_slope: float = 90.0
    mask: tuple[float, float, bool] | None = None
    moisture: tuple[float, float] = (0.0, 1.0)
    clearing: str = "any"

    def __post_init__(self):
        o = "SpeciesRule"
        if not isinstance(self.species, str) or self.species not in PRESETS:
            raise _err(o, "species", self.species, f"unknown species; presets: {', '.join(PRESETS)}")
        _set(self, "density", _real(o, "density", self.density, 0.0))
        _set(self, "min_distance", _real(o, "min_distance", self.min_distance, 0.01, 1000.0))
        _set(self, "scale", _pair(o, "scale", self.scale, 0.0, 100.0, lo_open=True))
        _set(self, "elevation", _pair(o, "elevation", self.elevation, -1e5, 1e5))
        _set(self, "max_slope", _real(o, "max_slope", self.max_slope, 0.0, 90.0))
        _set(self, "moisture", _pair(o, "moisture", self.moisture, 0.0, 1.0))
        if self.clearing not in CLEARING_MODES:
            raise _err(o, "clearing", self.clearing, f"must be one of {', '.join(CLEARING_MODES)}")
        packing = self.density / 1e4 * self.min_distance ** 2
        if packing > MAX_PACKING:
            top = MAX_PACKING / self.min_distance ** 2 * 1e4
            raise _err(o, "density", self.density,
                       f"too high for min_distance {self.min_distance:g} m (at most {top:.6g} per ha)")
        m = self.mask
        if m is not None:
            if isinstance(m, dict):
                unknown = set(m) - {"scale_m", "threshold", "invert"}
                if unknown:
                    raise _err(o, "mask", m, f"unknown keys {sorted(unknown)}")
                try:
                    m = (m["scale_m"], m["threshold"], m.get("invert", False))
                except KeyError as e:
                    raise _err(o, "mask", self.mask, f"missing key {e.args[0]!r}") from None
            if isinstance(m, (str, bytes)) or not hasattr(m, "__len__") or len(m) != 3:
                raise _err(o, "mask", m, "must be None or (scale_m, threshold, invert)")
            if not isinstance(m[2], bool):
                raise _err(o, "mask.invert", m[2], "must be a bool")
            m = (_real(o, "mask.scale_m", m[0], 0.0, 1e6, lo_open=True),
                 _real(o, "mask.threshold", m[1], 0.0, 1.0), m[2])
            _set(self, "mask", m)

    def to_dict(self) -> dict:
        d = {"species": self.species, "density": self.density, "min_distance": self.min_distance,
             "scale": list(self.scale), "elevation": list(self.elevation),
             "max_slope": self.max_slope, "mask": None if self.mask is None else list(self.mask)}
        # Landscape fields only when set, so the ids of worlds without them stay.
        if self.moisture != (0.0, 1.0):
            d["moisture"] = list(self.moisture)
        if self.clearing != "any":
            d["clearing"] = self.clearing
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "SpeciesRule":
        return cls(**_check_keys("SpeciesRule", d, cls.__dataclass_fields__, ("species", "density", "min_distance")))


@dataclass(frozen=True)
class TerrainSpec:
    """Fractal terrain: ``|height| <= amplitude`` metres (see :mod:`shared.world.terrain`).

    wavelength  metres of the first (largest) octave
    octaves     number of noise octaves (1..16)
    lacunarity  frequency factor per octave (> 1)
    gain        amplitude factor per octave (0..1]
    basins      ((x, z, radius, depth), ...): smooth bowls carved into the
                noise (depth metres at the centre, none beyond radius), for
                lakes under WorldSpec.water_level; heights then lie in
                [-amplitude - sum of depths, amplitude]
    """

    amplitude: float = 10.0
    wavelength: float = 200.0
    octaves: int = 4
    lacunarity: float = 2.0
    gain: float = 0.5
    basins: tuple[tuple[float, float, float, float], ...] = ()

    def __post_init__(self):
        o = "TerrainSpec"
        _set(self, "amplitude", _real(o, "amplitude", self.amplitude, 0.0, 1e4))
        _set(self, "wavelength", _real(o, "wavelength", self.wavelength, 0.0, 1e7, lo_open=True))
        _set(self, "octaves", _int(o, "octaves", self.octaves, 1, 16))
        _set(self, "lacunarity", _real(o, "lacunarity", self.lacunarity, 1.0, 16.0, lo_open=True))
        _set(self, "gain", _real(o, "gain", self.gain, 0.0, 1.0, lo_open=True))
        b = self.basins
        if isinstance(b, (str, bytes, dict)) or not hasattr(b, "__iter__"):
            raise _err(o, "basins", b, "must be a sequence of (x, z, radius, depth)")
        out = []
        for i, v in enumerate(b):
            if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 4:
                raise _err(o, f"basins[{i}]", v, "must be (x, z, radius, depth)")
            out.append((_real(o, f"basins[{i}].x", v[0], -MAX_ABS_COORD, MAX_ABS_COORD),
                        _real(o, f"basins[{i}].z", v[1], -MAX_ABS_COORD, MAX_ABS_COORD),
                        _real(o, f"basins[{i}].radius", v[2], 0.0, 1e5, lo_open=True),
                        _real(o, f"basins[{i}].depth", v[3], 0.0, 1e4)))
        if len(out) > MAX_BASINS:
            raise _err(o, "basins", f"{len(out)} basins", f"at most {MAX_BASINS}")
        _set(self, "basins", tuple(out))

    def to_dict(self) -> dict:
        d = {"amplitude": self.amplitude, "wavelength": self.wavelength, "octaves": self.octaves,
             "lacunarity": self.lacunarity, "gain": self.gain}
        if self.basins:
            d["basins"] = [list(b) for b in self.basins]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TerrainSpec":
        return cls(**_check_keys("TerrainSpec", d, cls.__dataclass_fields__, ()))


def _check_keys(owner: str, d, fields, required) -> dict:
    if not isinstance(d, dict):
        raise ValueError(f"{owner}: expected a table/object, got {type(d).__name__}")
    unknown = sorted(set(d) - set(fields))
    if unknown:
        raise ValueError(f"{owner}: unknown keys {unknown}; allowed: {sorted(fields)}")
    missing = [k for k in required if k not in d]
    if missing:
        raise ValueError(f"{owner}: missing keys {missing}")
    return dict(d)


@dataclass(frozen=True)
class WorldSpec:
    """A whole world. ``extent`` (x0, z0, x1, z1) metres or None for unbounded;
    ``tile_size`` metres per side of a base tile; ``species`` at most
    :data:`MAX_SPECIES` rules, their order is the species index of placement.

    Landscape (all pure functions of position, see :mod:`shared.world.placement`):
    water_level     None, or the height in metres below which the ground is
                    water: no plants there (a renderer draws the water plane)
    moisture_scale  wavelength in metres of the moisture field that
                    SpeciesRule.moisture reads
    clearings       None, or (scale_m, threshold, edge): clearings where a
                    noise in [0, 1] of wavelength scale_m (about uniform, so
                    about ``threshold`` of the ground) is below threshold; the
                    edge band is the noise within +-edge of threshold
    """

    name: str
    seed: int
    extent: tuple[float, float, float, float] | None = None
    tile_size: float = 50.0
    terrain: TerrainSpec = field(default_factory=TerrainSpec)
    species: tuple[SpeciesRule, ...] = ()
    water_level: float | None = None
    moisture_scale: float = 250.0
    clearings: tuple[float, float, float] | None = None

    def __post_init__(self):
        o = "WorldSpec"
        if not isinstance(self.name, str) or not self.name.strip():
            raise _err(o, "name", self.name, "must be a non-empty string")
        _set(self, "seed", _int(o, "seed", self.seed, 0, 2**64 - 1))
        _set(self, "tile_size", _real(o, "tile_size", self.tile_size, 0.0, 1e5, lo_open=True))
        if self.tile_size < 1.0:
            raise _err(o, "tile_size", self.tile_size, "must be at least 1 m")
        e = self.extent
        if e is not None:
            if isinstance(e, (str, bytes)) or not hasattr(e, "__len__") or len(e) != 4:
                raise _err(o, "extent", e, "must be None or (x0, z0, x1, z1)")
            e = tuple(_real(o, f"extent[{i}]", v, -MAX_ABS_COORD, MAX_ABS_COORD) for i, v in enumerate(e))
            if not (e[0] < e[2] and e[1] < e[3]):
                raise _err(o, "extent", self.extent, "inverted or empty: need x0 < x1 and z0 < z1")
            _set(self, "extent", e)
        if isinstance(self.terrain, dict):
            _set(self, "terrain", TerrainSpec.from_dict(self.terrain))
        if not isinstance(self.terrain, TerrainSpec):
            raise _err(o, "terrain", self.terrain, "must be a TerrainSpec")
        sp = self.species
        if isinstance(sp, (str, bytes, dict)) or not hasattr(sp, "__iter__"):
            raise _err(o, "species", sp, "must be a sequence of SpeciesRule")
        sp = tuple(SpeciesRule.from_dict(r) if isinstance(r, dict) else r for r in sp)
        for i, r in enumerate(sp):
            if not isinstance(r, SpeciesRule):
                raise _err(o, f"species[{i}]", r, "must be a SpeciesRule")
        if len(sp) > MAX_SPECIES:
            raise _err(o, "species", f"{len(sp)} rules", f"at most {MAX_SPECIES} rules")
        _set(self, "species", sp)
        if self.water_level is not None:
            _set(self, "water_level", _real(o, "water_level", self.water_level, -1e5, 1e5))
        _set(self, "moisture_scale", _real(o, "moisture_scale", self.moisture_scale, 0.0, 1e6, lo_open=True))
        c = self.clearings
        if c is not None:
            if isinstance(c, (str, bytes)) or not hasattr(c, "__len__") or len(c) != 3:
                raise _err(o, "clearings", c, "must be None or (scale_m, threshold, edge)")
            c = (_real(o, "clearings.scale_m", c[0], 0.0, 1e6, lo_open=True),
                 _real(o, "clearings.threshold", c[1], 0.0, 1.0),
                 _real(o, "clearings.edge", c[2], 0.0, 0.5))
            _set(self, "clearings", c)
        for i, r in enumerate(sp):
            if r.clearing in ("edge", "inside") and c is None:
                raise _err(o, f"species[{i}].clearing", r.clearing, "needs the world's clearings")

    @property
    def species_names(self) -> tuple[str, ...]:
        return tuple(r.species for r in self.species)

    def to_dict(self) -> dict:
        d = {"name": self.name, "seed": self.seed,
             "extent": None if self.extent is None else list(self.extent),
             "tile_size": self.tile_size, "terrain": self.terrain.to_dict(),
             "species": [r.to_dict() for r in self.species]}
        # Landscape fields only when set, so the ids of worlds without them stay.
        if self.water_level is not None:
            d["water_level"] = self.water_level
        if self.moisture_scale != 250.0:
            d["moisture_scale"] = self.moisture_scale
        if self.clearings is not None:
            d["clearings"] = list(self.clearings)
        return d

    def to_json(self, indent: int | None = None) -> str:
        if indent is None:
            return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return json.dumps(self.to_dict(), sort_keys=True, indent=indent)

    def __hash__(self) -> int:
        # Cached on the instance: placement's caches hash the world on every
        # call, and hashing the nested rules took about 2 % of tile-by-tile
        # generation. The hash of the fields, as the dataclass's own would be.
        cached = self.__dict__.get("_hash")
        if cached is None:
            cached = hash(tuple(getattr(self, f.name) for f in dataclass_fields(self)))
            _set(self, "_hash", cached)
        return cached

    def __getstate__(self) -> dict:
        # str hashes differ between processes: a pickled copy hashes afresh.
        state = dict(self.__dict__)
        state.pop("_hash", None)
        return state

    @property
    def id(self) -> str:
        # Cached on the instance: placement asks for it per tile.
        cached = self.__dict__.get("_id")
        if cached is None:
            cached = hashlib.sha256(self.to_json().encode("utf-8")).hexdigest()[:16]
            _set(self, "_id", cached)
        return cached

    @classmethod
    def from_dict(cls, d: dict) -> "WorldSpec":
        d = _check_keys("WorldSpec", d, cls.__dataclass_fields__, ("name", "seed"))
        if "terrain" in d:
            d["terrain"] = TerrainSpec.from_dict(d["terrain"])
        if "species" in d:
            if not isinstance(d["species"], list):
                raise _err("WorldSpec", "species", d["species"], "must be a list of species rules")
            d["species"] = tuple(SpeciesRule.from_dict(r) for r in d["species"])
        return cls(**d)

    @classmethod
    def from_json(cls, text: str | bytes) -> "WorldSpec":
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise ValueError(f"world JSON is malformed: {e}") from None
        return cls.from_dict(d)


def _rules(*rules) -> tuple[SpeciesRule, ...]:
    return tuple(SpeciesRule(*r[:3], **(r[3] if len(r) > 3 else {})) for r in rules)


# A mixed landscape: spruce on the higher ground, oak on the lower and drier,
# birch where it is moist; hazel as understory wherever it is not too dry,
# and fringing every clearing (its edge band, where no tree or fern grows);
# ferns carpet the rest of the forest floor (leaving the 25 m mask's gaps).
# Clearings (about 17 % of the ground) stay open but for the hazel fringe;
# the lake of mixed-300 (a basin under water_level) has none. Densities are
# before the filters (see SpeciesRule), tuned so that the counts land near
# the paper's 365,000 positions with some thousands of trees and tens of
# thousands of shrubs.
_MIXED_RULES = _rules(
    ("spruce", 520.0, 2.6, {"scale": (0.8, 1.2), "elevation": (-1.5, 10000.0), "max_slope": 35.0,
                            "clearing": "outside"}),
    ("oak", 450.0, 2.8, {"scale": (0.8, 1.25), "elevation": (-10000.0, 1.0), "moisture": (0.0, 0.75),
                         "max_slope": 30.0, "clearing": "outside"}),
    ("birch", 700.0, 2.2, {"scale": (0.8, 1.15), "moisture": (0.45, 1.0), "clearing": "outside"}),
    ("hazel", 7000.0, 0.7, {"scale": (0.7, 1.3), "mask": (40.0, 0.15, False), "moisture": (0.2, 1.0),
                            "clearing": "forest"}),
    ("fern", 86000.0, 0.2, {"scale": (0.6, 1.4), "mask": (25.0, 0.2, False), "clearing": "outside"}),
)
_MIXED_CLEARINGS = (160.0, 0.18, 0.05)

# A dense stand: the trees are near the packing limit of their min_distance.
_FOREST_RULES = _rules(
    ("spruce", 2000.0, 1.3, {"scale": (0.8, 1.2), "mask": (120.0, 0.5, False)}),
    ("oak", 1750.0, 1.4, {"scale": (0.8, 1.2), "mask": (120.0, 0.5, True)}),
    ("birch", 2000.0, 1.1, {"scale": (0.8, 1.15)}),
    ("hazel", 3000.0, 1.0, {"scale": (0.7, 1.3), "mask": (50.0, 0.5, False)}),
    ("fern", 4100.0, 0.5, {"scale": (0.6, 1.4), "mask": (30.0, 0.4, False)}),
)

# Sparse stands and open ground: hazel and ferns share one clearing noise.
_SMALL_RULES = _rules(
    ("spruce", 70.0, 5.5, {"scale": (0.85, 1.2), "mask": (60.0, 0.55, False)}),
    ("oak", 60.0, 6.5, {"scale": (0.85, 1.3), "mask": (60.0, 0.55, True)}),
    ("birch", 50.0, 4.5, {"scale": (0.8, 1.15), "mask": (45.0, 0.5, False)}),
    ("hazel", 900.0, 1.5, {"scale": (0.7, 1.3), "mask": (35.0, 0.45, False)}),
    ("fern", 14000.0, 0.35, {"scale": (0.6, 1.4), "mask": (35.0, 0.45, False)}),
)

BUILTIN_WORLDS: dict[str, WorldSpec] = {
    w.name: w
    for w in (
        WorldSpec("mixed-300", seed=300, extent=(-150.0, -150.0, 150.0, 150.0), tile_size=50.0,
                  terrain=TerrainSpec(amplitude=12.0, wavelength=250.0, octaves=4,
                                      basins=((-75.0, -25.0, 50.0, 7.0),)),
                  species=_MIXED_RULES, water_level=-6.0, clearings=_MIXED_CLEARINGS),
        WorldSpec("forest-1000", seed=1000, extent=(-500.0, -500.0, 500.0, 500.0), tile_size=50.0,
                  terrain=TerrainSpec(amplitude=30.0, wavelength=600.0, octaves=5), species=_FOREST_RULES),
        WorldSpec("small-forest-300", seed=301, extent=(-150.0, -150.0, 150.0, 150.0), tile_size=50.0,
                  terrain=TerrainSpec(amplitude=8.0, wavelength=220.0, octaves=4), species=_SMALL_RULES),
        # The mixed rules with neither clearings nor water: forest in every tile.
        WorldSpec("endless", seed=4242, extent=None, tile_size=50.0,
                  terrain=TerrainSpec(amplitude=25.0, wavelength=400.0, octaves=5), species=_MIXED_RULES),
    )
}
DEFAULT_WORLD = "mixed-300"


def load_world(spec: "WorldSpec | str | os.PathLike" = DEFAULT_WORLD) -> WorldSpec:
    """A world from a WorldSpec (returned as is), a built-in name, a built-in
    world's id, or a path to a ``.json`` / ``.toml`` file."""
    if isinstance(spec, WorldSpec):
        return spec
    if not isinstance(spec, (str, os.PathLike)):
        raise ValueError(f"load_world: expected a name, id or path, got {spec!r}")
    s = os.fspath(spec)
    if s in BUILTIN_WORLDS:
        return BUILTIN_WORLDS[s]
    for w in BUILTIN_WORLDS.values():
        if s == w.id:
            return w
    p = Path(s)
    if p.is_file():
        suffix = p.suffix.lower()
        if suffix == ".toml":
            try:
                d = tomllib.loads(p.read_text(encoding="utf-8"))
            except tomllib.TOMLDecodeError as e:
                raise ValueError(f"{p}: malformed TOML: {e}") from None
            return WorldSpec.from_dict(d)
        if suffix == ".json":
            return WorldSpec.from_json(p.read_bytes())
        raise ValueError(f"{p}: unsupported world file type {suffix!r} (use .json or .toml)")
    raise ValueError(f"unknown world {s!r}: not a built-in name ({', '.join(BUILTIN_WORLDS)}), "
                     "a built-in id, or an existing .json/.toml file")
