"""Species presets for the procedural generator (after Weber and Penn 1995).

Each preset is data only; :mod:`shared.plant.generator` turns it into a model.
Lengths are in metres, angles in degrees.
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Level:
    """How the branches of one recursion level grow out of their parents.

    ``children`` is the number of sub-branches of a parent of maximal length at
    the previous level (shorter parents get proportionally fewer).
    """

    children: int = 0
    length_ratio: float = 0.5      # child length / parent length
    length_var: float = 0.1
    start: float = 0.2             # where along the parent children begin (0..1)
    down: float = 45.0             # angle between parent tangent and child
    down_var: float = 10.0
    rotate: float = 137.5          # phyllotaxis step around the parent
    rotate_var: float = 10.0
    whorl: int = 1                 # children per whorl (conifers), 1 = spiral
    curve: float = 0.0             # total bend toward +Y over the branch
    curve_var: float = 5.0         # random bend per segment
    gravity: float = 0.0           # droop per unit length (bend toward -Y)
    segments: int = 6
    ring: int = 6
    taper: float = 0.9             # tip radius = base radius * (1 - taper)
    radius_power: float = 1.4      # child radius ~ parent radius * (l_child / l_parent) ** p


@dataclass(frozen=True)
class Leaves:
    """Foliage of the last ``levels`` branch levels."""

    shape: str = "ovate"           # shared.plant.textures leaf shape
    per_branch: int = 10           # leaves per branch of the leafy level(s)
    size: float = 0.1              # quad edge, metres
    size_var: float = 0.2
    mode: str = "radial"           # radial: stick out; along: sprays on the twig; strip: follow the branch
    levels: int = 1                # how many of the deepest levels carry leaves
    start: float = 0.3             # where along the branch leaves begin
    crossed: bool = False          # a second quad at 90 degrees (needle sprays)
    droop: float = 0.3
    color: tuple | None = None


@dataclass(frozen=True)
class Species:
    name: str
    kind: str                      # broadleaf, conifer, thin, shrub, ground
    height: float
    height_var: float
    trunk_ratio: float             # trunk base radius / height
    stems: int                     # level-0 stems (1 for trees)
    stem_spread: float             # degrees from vertical for several stems
    shape: str                     # Weber-Penn shape of the level-1 length envelope
    levels: tuple[Level, ...]      # levels[0] is the trunk, its ``children`` unused
    leaves: Leaves
    bark: str = "oak"
    tags: tuple = field(default_factory=tuple)


OAK = Species(
    name="oak", kind="broadleaf", height=14.0, height_var=0.15, trunk_ratio=0.028,
    stems=1, stem_spread=0.0, shape="tend_flame", bark="oak",
    levels=(
        Level(segments=12, ring=16, taper=0.55, curve_var=3.0),
        Level(children=26, length_ratio=0.55, length_var=0.15, start=0.35, down=55, down_var=12,
              curve=12, curve_var=8, gravity=0.01, segments=10, ring=10, taper=0.8, radius_power=1.2),
        Level(children=11, length_ratio=0.5, length_var=0.2, start=0.15, down=45, down_var=15,
              curve=-10, curve_var=12, gravity=0.03, segments=6, ring=6, taper=0.85),
        Level(children=9, length_ratio=0.45, length_var=0.25, start=0.2, down=40, down_var=15,
              curve=0, curve_var=15, gravity=0.02, segments=4, ring=3, taper=0.9),
    ),
    leaves=Leaves(shape="lobed", per_branch=42, size=0.26, size_var=0.25, start=0.05, levels=2, droop=0.4),
)

SPRUCE = Species(
    name="spruce", kind="conifer", height=18.0, height_var=0.15, trunk_ratio=0.018,
    stems=1, stem_spread=0.0, shape="conical", bark="conifer",
    levels=(
        Level(segments=14, ring=12, taper=0.97, curve_var=1.0),
        Level(children=96, length_ratio=0.32, length_var=0.1, start=0.08, down=82, down_var=6,
              whorl=6, rotate=37.0, rotate_var=6, curve=8, curve_var=4, gravity=0.02,
              segments=6, ring=5, taper=0.9, radius_power=1.0),
        Level(children=24, length_ratio=0.32, length_var=0.2, start=0.05, down=60, down_var=10,
              rotate=180.0, rotate_var=25, curve=0, curve_var=6, gravity=0.06,
              segments=3, ring=3, taper=0.9),
    ),
    leaves=Leaves(shape="needles", per_branch=8, size=0.5, size_var=0.15, mode="along",
                  levels=2, start=0.0, crossed=True, droop=0.05),
)

BIRCH = Species(
    name="birch", kind="thin", height=16.0, height_var=0.12, trunk_ratio=0.012,
    stems=1, stem_spread=0.0, shape="tend_flame", bark="birch",
    levels=(
        Level(segments=12, ring=12, taper=0.85, curve_var=2.5),
        Level(children=34, length_ratio=0.38, length_var=0.2, start=0.4, down=38, down_var=10,
              curve=-25, curve_var=8, gravity=0.05, segments=7, ring=6, taper=0.9, radius_power=1.3),
        Level(children=10, length_ratio=0.55, length_var=0.25, start=0.2, down=35, down_var=12,
              curve=-20, curve_var=12, gravity=0.35, segments=4, ring=3, taper=0.9),
    ),
    leaves=Leaves(shape="small", per_branch=48, size=0.21, size_var=0.2, start=0.1, droop=0.6),
)

HAZEL = Species(
    name="hazel", kind="shrub", height=3.0, height_var=0.2, trunk_ratio=0.012,
    stems=7, stem_spread=28.0, shape="spherical", bark="shrub",
    levels=(
        Level(segments=7, ring=6, taper=0.8, curve=-12, curve_var=5),
        Level(children=10, length_ratio=0.45, length_var=0.25, start=0.3, down=45, down_var=15,
              curve=-5, curve_var=12, gravity=0.05, segments=4, ring=4, taper=0.85),
        Level(children=5, length_ratio=0.5, length_var=0.25, start=0.2, down=40, down_var=15,
              curve_var=15, gravity=0.05, segments=2, ring=3, taper=0.9),
    ),
    leaves=Leaves(shape="shrub", per_branch=10, size=0.3, size_var=0.25, start=0.1, levels=2),
)

FERN = Species(
    name="fern", kind="ground", height=0.9, height_var=0.2, trunk_ratio=0.008,
    stems=14, stem_spread=55.0, shape="cylindrical", bark="green",
    levels=(Level(segments=8, ring=3, taper=0.8, curve=-70, curve_var=6, gravity=0.0),),
    leaves=Leaves(shape="frond", per_branch=1, size=0.32, size_var=0.15, mode="strip", start=0.15),
)

PRESETS: dict[str, Species] = {s.name: s for s in (OAK, SPRUCE, BIRCH, HAZEL, FERN)}


def get_species(name: str) -> Species:
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown species {name!r}; presets: {', '.join(PRESETS)}") from None
