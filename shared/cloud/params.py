"""The build parameters of a billboard cloud: their one home, defaults and validation.

Whoever builds a cloud (the server's recipes, the bake CLI, the benchmarks)
takes its parameters from :func:`build_params`, so the budget and every other
default are written once, and the full set is what a cloud's id hashes.
"""
from __future__ import annotations

from shared.cloud.billboards import METHODS

BILLBOARD_BUDGET = 64       # billboards of a plant's full cloud (near band and middle ring)
COARSE_BUDGET = 6           # billboards of the coarse cloud (outer middle ring, far tiles)
COARSE_ATLAS = 256          # texels per side of the coarse cloud's atlas
# A plant's cloud LOD chain, finest first: (billboards, atlas texels per side, refined). The
# client picks a level by projected height (shared.world.tiles.LodConfig.cloud_switch_px); far
# tiles merge the coarse level. Each level is planned for its own budget (the branch hierarchy
# cut at a level, shared.cloud.billboards). No served level is refined into layers
# (shared.cloud.refine, the default of a cloud built on its own): refined layers span the crown,
# large sparse quads, and on a CPU rasteriser every fragment they cover costs. Measured with
# bench/frame_budget.py at 1024 x 768: the refined 64-billboard level made the near frames of the
# small-forest-300 walk rasterise 62 and 144 fragments a pixel instead of 34 and 55 (1.8 to 2.6x)
# for SSIM +0.012 and +0.005; every level refined, forest-1000 rasterised 454 instead of 229.
CLOUD_CHAIN = ((BILLBOARD_BUDGET, 1024, False), (16, 512, False), (COARSE_BUDGET, COARSE_ATLAS, False),
               (2, 128, False))
COARSE_LEVEL = 2
# The chain level a horizon tile's slices are drawn from when it is baked (its plants' 16-billboard
# clouds, not the coarse 6 that far tiles merge): slices are used from 52 m at 1024 x 768, where the
# coarse clouds' missing trunks and loose cards showed along every forest edge. On
# bench/frame_budget.py's cameras SSIM against the geometry +0.002 to +0.004 a frame, colour error
# 5.9 -> 5.6 (mixed-300); the bake takes 0.42 to 0.44 s a tile instead of 0.25 to 0.30, the tile's
# bytes 1 to 5 % more (docs/results.md). The client draws the same slices either way.
HORIZON_LEVEL = 1
# What the chain's levels keep of the earlier defaults: the frame budget and the wire were
# measured with them (bench/frame_budget.py, bench/bench_wire.py), and unrefined clouds in
# 1024 and smaller atlases fill the gaps of their deeper layers with the larger growth.
# No slab candidates either: slabs span the crown, as refined layers do.
CHAIN_OVERRIDES = {"leaf_grow": 1.3, "texels_across": 512, "slab_families": ()}

# How a served asset's atlases are encoded (shared.cloud.atlas_codec.encode_atlas arguments, and
# alpha_of: the atlas whose equal alpha an atlas shares, stored once; see BillboardCloud.to_bytes).
# A species cloud is seen up close (band and middle ring): its normals, flat per leaf, go lossless,
# a third of the bytes of lossy grey planes (as chroma WebP turned them by 2 to 11 degrees and
# cut frame SSIM to 0.91). Visibility (sky, and the sun's side as a gradient) goes as grey planes:
# as chroma it lost 9.5 levels; at half resolution its mean error doubled (3 to 5.6 levels).
# Back, pre-lit and visibility share the colour's coverage mask, stored once.
# A horizon tile is seen from 600 m on: plain WebP at lower quality leaves frames at SSIM > 0.99.
CLOUD_CODECS = {"color": {"quality": 90}, "back": {"quality": 90, "alpha_of": "color"},
                "prelit": {"quality": 90, "alpha_of": "color"}, "normal": {"quality": 80, "lossless": True},
                "visibility": {"quality": 80, "planes": True, "alpha_of": "color"}}
HORIZON_CODECS = {"color": {"quality": 75}, "normal": {"quality": 50}, "visibility": {"quality": 60}}

DEFAULTS = {
    "method": "hierarchy",
    "n_billboards": BILLBOARD_BUDGET,
    # The largest atlas: its side follows the budget and the texel target up to this. At 64
    # quads the refined layers hold 0.44 to 0.64 of the target in 1024; in 2048, with less
    # growth (below), 9 models at 16 views scored IoU 0.810 against 0.800 at 64 quads and
    # 0.818 against 0.788 at 128. 4096 gave 0.821 at 128 for a 13 to 17 s build.
    "atlas_size": 2048,
    "min_atlas_size": COARSE_ATLAS,  # the smallest (coarse clouds share one size: min = max)
    # Texel target: texels over the plant's bounding diagonal, about 3 a pixel where the
    # metric draws the plant's bounding sphere 256 px across (768 against 512: IoU 0.814
    # against 0.810 at 64 quads, the fern's atlas 0.866 -> 0.890).
    "texels_across": 768,
    "turn_leaves": True,        # leaves turned parallel to their plane keep their whole area
    # and grow a little: growth makes up for the gaps that leaves at many depths fill for each
    # other, and for lost texels. With 1024 atlases 1.3 was best (IoU +0.025 on two trees at
    # 64 quads, 1.15: +0.015); in 2048, 9 models at 64 quads: 1.0 0.796, 1.15 0.810, 1.3 0.802.
    "leaf_grow": 1.15,
    "random_state": 0,
    "flat_threshold": 0.25,
    "crossed_triangles": "best",  # each triangle on its best plane; "all": the paper's crossed planes
    "refine": True,             # then more planes where the error is largest (shared.cloud.refine)
    # From this budget on the trunk is a crossed pair through its axis (0: never). At 64
    # quads, 16 views: IoU +0.012 to +0.021 on the birch, aspen and oak, within 0.002 on
    # the bushes and the fern; at 16 the two quads cost more than they give (-0.005..+0.014).
    "trunk_pair_from": 32,
    # Candidates beside the planner's: the whole plant on slab families (shared.cloud.slabs),
    # the plan kept the one whose picture is nearest the plant's (server.bake.select).
    "slab_families": ("axes_diagonals",),
    "box_method": "jitter",
    "prelit_sun": (35.0, 50.0),  # azimuth, elevation in degrees
}


def build_params(**overrides) -> dict:
    """The full, validated parameter set (what the content id hashes)."""
    unknown = set(overrides) - set(DEFAULTS)
    if unknown:
        raise ValueError(f"unknown cloud parameters: {sorted(unknown)}")
    p = {**DEFAULTS, **{k: v for k, v in overrides.items() if v is not None}}
    if p["method"] not in METHODS:
        raise ValueError(f"method {p['method']!r} must be one of {METHODS}")
    if not isinstance(p["n_billboards"], int) or not 1 <= p["n_billboards"] <= 4096:
        raise ValueError(f"n_billboards {p['n_billboards']!r} must be an int in 1..4096")
    for key in ("atlas_size", "min_atlas_size"):
        v = p[key]
        if not isinstance(v, int) or v < 16 or v & (v - 1):
            raise ValueError(f"{key} {v!r} must be a power of two >= 16")
    p["min_atlas_size"] = min(p["min_atlas_size"], p["atlas_size"])
    if not p["texels_across"] > 0:
        raise ValueError(f"texels_across {p['texels_across']!r} must be > 0")
    if not isinstance(p["trunk_pair_from"], int) or p["trunk_pair_from"] < 0:
        raise ValueError(f"trunk_pair_from {p['trunk_pair_from']!r} must be an int >= 0 (0: no trunk pair)")
    p["turn_leaves"] = bool(p["turn_leaves"])
    p["refine"] = bool(p["refine"])
    if not 0.5 <= p["leaf_grow"] <= 2.0:
        raise ValueError(f"leaf_grow {p['leaf_grow']!r} must be within 0.5..2")
    p["leaf_grow"] = float(p["leaf_grow"])
    p["prelit_sun"] = [float(x) for x in p["prelit_sun"]]
    from shared.cloud.slabs import FAMILIES
    fams = p["slab_families"]
    try:
        fams = [f for f in fams.split(",") if f] if isinstance(fams, str) else list(fams)
    except TypeError:
        raise ValueError(f"slab_families {fams!r} must be a list of names or a comma-separated string") from None
    bad = [f for f in fams if not isinstance(f, str) or f not in FAMILIES]
    if bad:
        raise ValueError(f"slab_families {bad!r} must be among {sorted(FAMILIES)}")
    p["slab_families"] = list(dict.fromkeys(fams))  # once each, in the order given (it breaks ties)
    return p
