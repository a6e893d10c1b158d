"""Implicit forest placement: determinism, seams, spacing, densities, encoding."""
import dataclasses
import hashlib
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial import cKDTree

from shared.wire.instances import TilePlants, decode_instances, encode_instances
from shared.world import placement as P
from shared.world.placement import (
    count_plants,
    cross_distance,
    mask_value,
    plants_in_region,
    plants_in_tile,
    precedence,
    tiles_in_region,
)
from shared.world.terrain import height, slope_deg
from shared.world.spec import BUILTIN_WORLDS, MAX_ABS_COORD, SpeciesRule, TerrainSpec, WorldSpec

ROOT = Path(__file__).resolve().parents[3]
MIXED = BUILTIN_WORLDS["mixed-300"]
FOREST = BUILTIN_WORLDS["forest-1000"]
SMALL = BUILTIN_WORLDS["small-forest-300"]
ENDLESS = BUILTIN_WORLDS["endless"]
TREES = {"spruce", "oak", "birch"}
BLOCK = [(tx, tz) for tz in (-1, 0, 1) for tx in (-1, 0, 1)]


def digest(p: TilePlants) -> str:
    h = hashlib.sha256()
    for a in (p.positions, p.rotation, p.scale, p.species):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def block(world, tiles=BLOCK) -> TilePlants:
    ps = [plants_in_tile(world, tx, tz) for tx, tz in tiles]
    return TilePlants(*(np.concatenate([getattr(p, f) for p in ps])
                        for f in ("positions", "rotation", "scale", "species")))


def by_name(world, per_rule) -> dict:
    """Counts per rule summed per species name, as count_plants reports them."""
    out = {}
    for r, n in zip(world.species, per_rule):
        out[r.species] = out.get(r.species, 0) + int(n)
    return out


@pytest.fixture(scope="module")
def blocks():
    return {w.name: block(w) for w in (MIXED, FOREST, SMALL)}


@pytest.fixture(scope="module")
def counts():
    return {w.name: count_plants(w) for w in (MIXED, FOREST, SMALL)}


# ---------------------------------------------------------------- basics


def test_tile_arrays_and_bounds():
    p = plants_in_tile(MIXED, 1, -2)
    n = len(p)
    assert n > 1000
    assert p.positions.shape == (n, 3) and p.positions.dtype == np.float32
    assert p.rotation.shape == (n,) and p.rotation.dtype == np.float32
    assert p.scale.dtype == np.float32 and p.species.dtype == np.uint8
    ts = MIXED.tile_size
    x, z = p.positions[:, 0], p.positions[:, 2]
    assert np.all((x >= 1 * ts) & (x <= 2 * ts) & (z >= -2 * ts) & (z <= -1 * ts))
    assert np.all((p.rotation >= 0) & (p.rotation < 2 * np.pi))
    assert p.rotation.std() > 1.5  # spread over the full turn
    for i, rule in enumerate(MIXED.species):
        s = p.scale[p.species == i]
        assert np.all((s >= np.float32(rule.scale[0])) & (s <= np.float32(rule.scale[1])))
    # sorted by species, then cell (rows of z)
    assert np.all(np.diff(p.species.astype(int)) >= 0)
    ferns = p.positions[p.species == MIXED.species_names.index("fern")]
    cell = P._plans(MIXED)[-1].cell
    row = np.floor(ferns[:, 2].astype(np.float64) / cell)
    assert np.all(np.diff(row) >= 0)


def test_plants_stand_on_the_terrain(blocks):
    for name, p in blocks.items():
        w = BUILTIN_WORLDS[name]
        y = height(w, p.positions[:, 0].astype(np.float64), p.positions[:, 2].astype(np.float64))
        assert np.max(np.abs(y - p.positions[:, 1])) < 1e-3, name


def test_no_global_rng_is_used():
    np.random.seed(0)
    state = np.random.get_state()[1].copy()
    a = plants_in_tile(MIXED, 0, 0)
    assert np.array_equal(np.random.get_state()[1], state)
    np.random.seed(99)
    assert digest(plants_in_tile(MIXED, 0, 0)) == digest(a)


# ---------------------------------------------------------------- determinism


def test_deterministic_and_order_independent():
    ref = {t: digest(plants_in_tile(FOREST, *t)) for t in BLOCK}
    P._plans.cache_clear()
    for t in reversed(BLOCK):
        assert digest(plants_in_tile(FOREST, *t)) == ref[t]
    P._plans.cache_clear()
    # a tile alone, after generating far-away tiles first
    plants_in_tile(FOREST, 7, -9)
    assert digest(plants_in_tile(FOREST, 0, 1)) == ref[(0, 1)]
    # an equal spec built separately (no shared caches) gives the same plants
    clone = WorldSpec.from_json(FOREST.to_json())
    assert digest(plants_in_tile(clone, 1, 1)) == ref[(1, 1)]


def test_region_is_the_union_of_its_tiles():
    tiles = block(MIXED, [(0, 0), (1, 0), (0, 1), (1, 1)])
    region = plants_in_region(MIXED, (0, 0, 100, 100))
    key_t = np.lexsort(tiles.positions.T)
    key_r = np.lexsort(region.positions.T)
    np.testing.assert_array_equal(tiles.positions[key_t], region.positions[key_r])
    np.testing.assert_array_equal(tiles.species[key_t], region.species[key_r])
    np.testing.assert_array_equal(tiles.rotation[key_t], region.rotation[key_r])


@settings(max_examples=60, deadline=None)
@given(st.data())
def test_candidates_of_a_box_are_those_of_a_larger_box_inside_it(data):
    """_candidates compares positions with the box only in the border cells
    that can lie outside it: the same candidates as comparing all of them,
    for boxes anywhere (far out, where float rounding is coarse) and edges on
    or next to cell bounds."""
    plan = data.draw(st.sampled_from(P._plans(MIXED) + P._plans(FOREST)))
    c = plan.cell
    on_cell = st.integers(-4 * 10**7, 4 * 10**7).map(lambda i: i * c)
    edge = st.one_of(st.floats(-MAX_ABS_COORD / 2, MAX_ABS_COORD / 2), on_cell,
                     on_cell.map(lambda v: float(np.nextafter(v, -np.inf))),
                     on_cell.map(lambda v: float(np.nextafter(v, np.inf))))
    x0, z0 = data.draw(edge), data.draw(edge)
    x1 = x0 + data.draw(st.sampled_from([c, 2 * c, 3 * c])) if data.draw(st.booleans()) else \
        data.draw(st.floats(x0 + 0.01, x0 + 30.0))
    z1 = data.draw(st.floats(z0 + 0.01, z0 + 30.0))
    if not (x0 < x1 and z0 < z1):
        return
    x, z, _, _, _ = P._candidates(plan, (x0, z0, x1, z1))
    g = 4 * c
    bx, bz, _, _, _ = P._candidates(plan, (x0 - g, z0 - g, x1 + g, z1 + g))
    inside = (bx >= x0) & (bx < x1) & (bz >= z0) & (bz < z1)
    assert inside.any() or x.size == 0
    np.testing.assert_array_equal(x, bx[inside])
    np.testing.assert_array_equal(z, bz[inside])


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32), st.sampled_from([25.0, 120.0, 250.0]), st.floats(-1e6, 1e6),
       st.sampled_from(["above", "below", "band", "node"]), st.floats(0.1, 0.9))
def test_field_tests_settled_by_lattice_cells_match_the_interpolated_values(seed, scale, at, kind, t):
    """_field_keep decides most points from their lattice cell's corners and
    interpolates only the rest: the same booleans as testing every
    interpolated value, also for thresholds equal to a node's value."""
    world = dataclasses.replace(MIXED, seed=seed)
    field = P._mask_field(world, scale)
    rng = np.random.default_rng(seed)
    x = at + rng.uniform(0.0, 6 * scale, 12000)
    z = -at + rng.uniform(0.0, 6 * scale, 12000)
    if kind == "node":  # a threshold right on a lattice node's value
        t = float(P._mask_chunk(*field, int(x[0] // (scale / 16)) // 64, int(z[0] // (scale / 16)) // 64)[7])
    lo, hi, exact = {"above": (t, math.inf, lambda v: v >= t), "below": (-math.inf, t, lambda v: v < t),
                     "band": (t / 2, t, lambda v: (v >= t / 2) & (v <= t)),
                     "node": (t, math.inf, lambda v: v >= t)}[kind]
    got = P._field_keep(field, x, z, lo, hi, exact)
    want = exact(P._field(*field, x, z))
    assert 0 < want.sum() < want.size or kind == "node"
    np.testing.assert_array_equal(got, want)


def test_cached_blocks_give_the_tiles_generated_alone():
    """plants_in_tile serves sparse tiles from cached blocks of tiles: bit for
    bit the plants of the tile generated on its own, whatever was cached."""
    for w in (FOREST, SMALL, MIXED):
        n, ox, oz = P._block_grid(w)
        assert n > 1 or w is MIXED, w.name  # mixed-300's dense tiles go alone
        tiles = [(ox, oz), (ox + n - 1, oz), (ox + n, oz + n - 1), (-1, -1), (0, 0), (2, -3)]
        P._tile_block.cache_clear()
        for t in tiles:
            alone = P._to_plants(w, P._region_arrays(w, P._tile_box(w, *t)))
            assert digest(plants_in_tile(w, *t)) == digest(alone), (w.name, t)
        # a served tile is a copy: changing it leaves the cache alone
        p = plants_in_tile(w, 0, 0)
        ref = digest(p)
        p.positions[:] = 0
        assert digest(plants_in_tile(w, 0, 0)) == ref


_CHILD = """
import hashlib, numpy as np
from shared.world.spec import BUILTIN_WORLDS
from shared.wire.instances import encode_instances
from shared.world.placement import plants_in_tile
for name, tx, tz in (("mixed-300", 1, -1), ("endless", 123456, -654321), ("forest-1000", -3, 2)):
    w = BUILTIN_WORLDS[name]
    p = plants_in_tile(w, tx, tz)
    h = hashlib.sha256()
    for a in (p.positions, p.rotation, p.scale, p.species):
        h.update(np.ascontiguousarray(a).tobytes())
    print(h.hexdigest(), hashlib.sha256(encode_instances(w, tx, tz, p)).hexdigest())
"""


def test_deterministic_across_processes():
    out = subprocess.run([sys.executable, "-c", _CHILD], cwd=ROOT, capture_output=True, text=True,
                         check=True, timeout=120).stdout.split()
    mine = []
    for name, tx, tz in (("mixed-300", 1, -1), ("endless", 123456, -654321), ("forest-1000", -3, 2)):
        w = BUILTIN_WORLDS[name]
        p = plants_in_tile(w, tx, tz)
        mine += [digest(p), hashlib.sha256(encode_instances(w, tx, tz, p)).hexdigest()]
    assert out == mine


# ---------------------------------------------------------------- spacing


@pytest.mark.parametrize("name", ["mixed-300", "forest-1000", "small-forest-300"])
def test_min_distance_within_species_across_borders(blocks, name):
    w = BUILTIN_WORLDS[name]
    p = blocks[name]
    ts = w.tile_size
    across_borders = 0
    for i, rule in enumerate(w.species):
        xz = p.positions[p.species == i][:, [0, 2]].astype(np.float64)
        if len(xz) < 2:
            continue
        tree = cKDTree(xz)
        r = rule.min_distance
        # float32 positions: allow their rounding (~1e-5 m here)
        assert len(tree.query_pairs(r - 1e-4, output_type="ndarray")) == 0, rule.species
        pairs = tree.query_pairs(1.5 * r, output_type="ndarray")
        tile = np.floor(xz / ts)
        across_borders += int(np.any(tile[pairs[:, 0]] != tile[pairs[:, 1]], axis=1).sum())
    # the block really holds close neighbours on both sides of tile borders
    assert across_borders > 20


def test_no_seams_at_tile_borders():
    """As many plants (and as close) next to tile borders as anywhere else."""
    w = WorldSpec("seams", 3, terrain=TerrainSpec(amplitude=0.0),
                  species=(SpeciesRule("fern", 30000, 0.3), SpeciesRule("hazel", 2000, 1.2)))
    p = block(w, [(tx, tz) for tz in range(-2, 2) for tx in range(-2, 2)])
    xz = p.positions[p.species == 0][:, [0, 2]].astype(np.float64)
    off = np.mod(xz, w.tile_size)
    edge = np.minimum(off, w.tile_size - off).min(axis=1)   # to the nearest border line
    band = 0.3
    expected = len(xz) * (1 - (1 - 2 * band / w.tile_size) ** 2)
    assert abs(np.sum(edge < band) - expected) < 0.1 * expected
    # nearest-neighbour distances of plants at borders look like those inside
    d, _ = cKDTree(xz).query(xz, k=2)
    nn = d[:, 1]
    inner = (edge > 2) & (np.abs(xz) < 95).all(axis=1)
    at = (edge < band) & (np.abs(xz) < 95).all(axis=1)
    assert abs(np.median(nn[at]) - np.median(nn[inner])) < 0.03


@pytest.mark.parametrize("name", ["mixed-300", "forest-1000", "small-forest-300"])
def test_precedence_between_species(blocks, name):
    """Lower-ranked plants keep sqrt(r_a * r_b) from higher-ranked ones."""
    w = BUILTIN_WORLDS[name]
    p = blocks[name]
    order = precedence(w)
    for pos, a in enumerate(order):
        pa = p.positions[p.species == a][:, [0, 2]]
        for b in order[:pos]:
            pb = p.positions[p.species == b][:, [0, 2]]
            if len(pa) == 0 or len(pb) == 0:
                continue
            d, _ = cKDTree(pb).query(pa, k=1)
            assert d.min() >= cross_distance(w, a, b) - 1e-4, (w.species[a].species, w.species[b].species)


@pytest.mark.parametrize("name", ["mixed-300", "forest-1000"])
def test_trees_never_stand_inside_each_other(blocks, name):
    """Trees of different species: at least the smallest tree-tree cross distance apart."""
    w = BUILTIN_WORLDS[name]
    p = blocks[name]
    idx = [i for i, r in enumerate(w.species) if r.species in TREES]
    limit = min(cross_distance(w, a, b) for a in idx for b in idx if a != b)
    assert limit >= 1.0
    sel = np.isin(p.species, idx)
    xz, sp = p.positions[sel][:, [0, 2]], p.species[sel]
    pairs = cKDTree(xz).query_pairs(limit - 1e-4, output_type="ndarray")
    assert len(pairs) > 0  # closer pairs exist, but only within a species
    assert np.all(sp[pairs[:, 0]] == sp[pairs[:, 1]])
    # shrubs and ferns keep their (smaller) distance from every tree too
    for a, r in enumerate(w.species):
        if r.species in TREES:
            continue
        d, _ = cKDTree(xz).query(p.positions[p.species == a][:, [0, 2]], k=1)
        assert d.min() >= min(cross_distance(w, a, t) for t in idx) - 1e-4


# ---------------------------------------------------------------- densities


def flat_world(rules, extent, seed=5):
    return WorldSpec("flat", seed, extent=extent, terrain=TerrainSpec(amplitude=0.0), species=tuple(rules))


@pytest.mark.parametrize("density, r, side", [
    (30000.0, 0.3, 100.0),     # dense ground cover, near the packing limit
    (1200.0, 1.7, 200.0),      # rho = 0.9, thinning keeps ~95 %
    (400.0, 2.0, 400.0),       # mid-range rho
    (20.0, 3.0, 1000.0),       # sparse: rho = 0.25, almost a thinned jittered grid
])
def test_density_matches_the_spec(density, r, side):
    w = flat_world([SpeciesRule("oak", density, r)], (-side / 2, -side / 2, side / 2, side / 2))
    expected = density * side * side / 1e4
    got = count_plants(w)["oak"]
    tol = max(0.02 * expected, 4 * math.sqrt(expected))
    assert abs(got - expected) <= tol, (got, expected)


def test_density_of_the_top_rank_is_unaffected_by_others():
    rules = [SpeciesRule("spruce", 220, 4.0), SpeciesRule("fern", 20000, 0.3), SpeciesRule("hazel", 2000, 1.2)]
    w = flat_world(rules, (-150, -150, 150, 150))
    c = count_plants(w)
    assert abs(c["spruce"] - 220 * 9) <= 0.05 * 220 * 9
    alone = count_plants(flat_world(rules[1:2], w.extent))["fern"]
    assert c["fern"] < 0.95 * alone  # precedence removed ferns near trees and shrubs


def test_filters_hold_and_bind():
    hilly = TerrainSpec(amplitude=30.0, wavelength=150.0, octaves=4)
    free = SpeciesRule("hazel", 2000, 1.0)
    rule = dataclasses.replace(free, elevation=(-8.0, 12.0), max_slope=14.0, mask=(40.0, 0.4, False))
    inv = dataclasses.replace(rule, mask=(40.0, 0.4, True))
    ext = (-200, -200, 200, 200)
    mk = lambda r: WorldSpec("hilly", 9, extent=ext, terrain=hilly, species=(r,))
    w = mk(rule)
    n_free, n_rule, n_inv = (count_plants(mk(r))["hazel"] for r in (free, rule, inv))
    assert n_rule < 0.8 * n_free and n_inv < 0.8 * n_free
    p = plants_in_region(w, ext)
    x, y, z = (p.positions[:, k].astype(np.float64) for k in range(3))
    assert np.all((y >= -8.0 - 1e-3) & (y <= 12.0 + 1e-3))
    assert np.all(slope_deg(w, x, z) <= 14.0 + 0.05)
    assert np.all(mask_value(w, 40.0, x, z) >= 0.4 - 1e-4)
    # the mask is about uniform: a threshold of t keeps about 1 - t of the ground
    m = mask_value(w, 40.0, *np.random.default_rng(0).uniform(-2000, 2000, (2, 20000)))
    assert np.all((m >= 0) & (m <= 1))
    assert abs(np.mean(m >= 0.4) - 0.6) < 0.08
    mask_only = count_plants(mk(dataclasses.replace(free, mask=(40.0, 0.4, False))))["hazel"]
    mask_inv = count_plants(mk(dataclasses.replace(free, mask=(40.0, 0.4, True))))["hazel"]
    assert mask_only + mask_inv == n_free  # inverted masks are exact complements


def test_plants_only_inside_the_extent():
    ext = (-70.0, -30.0, 80.0, 45.0)
    w = flat_world([SpeciesRule("fern", 10000, 0.4), SpeciesRule("oak", 200, 4.0)], ext)
    n = 0
    for tx, tz in tiles_in_region(w):
        p = plants_in_tile(w, tx, tz)
        x, z = p.positions[:, 0], p.positions[:, 2]
        assert np.all((x >= ext[0]) & (x < ext[2]) & (z >= ext[1]) & (z < ext[3]))
        n += len(p)
    assert n == sum(count_plants(w).values()) > 0
    assert len(plants_in_tile(w, 5, 5)) == 0 and len(plants_in_tile(w, -3, 0)) == 0


# ---------------------------------------------------------------- built-in worlds


def test_forest_1000_has_390k_positions(counts):
    total = sum(counts["forest-1000"].values())
    assert abs(total - 390_000) <= 0.05 * 390_000, counts["forest-1000"]
    trees = sum(v for k, v in counts["forest-1000"].items() if k in TREES)
    assert trees > total / 2  # mostly trees


def test_mixed_300_range(counts):
    c = counts["mixed-300"]
    total = sum(c.values())
    assert 300_000 <= total <= 400_000, c
    trees = sum(v for k, v in c.items() if k in TREES)
    assert 2000 <= trees <= 10_000           # a few thousand trees
    assert c["fern"] + c["hazel"] > 0.9 * total   # mostly ground plants and shrubs
    assert all(v > 0 for v in c.values())
    assert abs(total - 365_000) <= 0.05 * 365_000   # the paper's scene
    assert c["hazel"] >= 20_000                     # tens of thousands of shrubs
    assert c["fern"] < 0.95 * total                 # no longer a fern carpet
    assert all(c[s] >= 500 for s in TREES)          # a real mix of trees


def test_small_forest_is_smaller(counts):
    s, m = counts["small-forest-300"], counts["mixed-300"]
    assert sum(v for k, v in s.items() if k in TREES) < sum(v for k, v in m.items() if k in TREES)
    assert sum(s.values()) < sum(m.values())


# ---------------------------------------------------------------- counting and regions


def test_count_plants_agrees_with_tiles_and_reports_progress():
    region = (-100.0, -50.0, 50.0, 100.0)  # tile-aligned: 3 x 3 tiles
    tiles = list(tiles_in_region(MIXED, region))
    assert len(tiles) == 9
    by_tile = np.bincount(np.concatenate([plants_in_tile(MIXED, *t).species for t in tiles]),
                          minlength=len(MIXED.species))
    calls = []
    c = count_plants(MIXED, region, progress=lambda done, total: calls.append((done, total)))
    assert c == by_name(MIXED, by_tile)
    assert calls[-1] == (9, 9) and all(a[0] <= b[0] for a, b in zip(calls, calls[1:]))
    odd = (-61.3, -17.9, 33.3, 12.1)
    p = plants_in_region(MIXED, odd)
    assert count_plants(MIXED, odd) == by_name(MIXED, np.bincount(p.species, minlength=len(MIXED.species)))


def test_tiles_in_region():
    assert list(tiles_in_region(MIXED, (0, 0, 50, 50))) == [(0, 0)]
    assert list(tiles_in_region(MIXED, (0, 0, 50.5, 50))) == [(0, 0), (1, 0)]
    assert len(list(tiles_in_region(MIXED))) == 36
    # clipped to the extent
    assert list(tiles_in_region(MIXED, (100, 100, 1000, 1000))) == [(2, 2)]
    assert list(tiles_in_region(MIXED, (500, 500, 600, 600))) == []
    assert len(list(tiles_in_region(ENDLESS, (-1e6, 0, -1e6 + 100, 50)))) == 2


def test_count_and_region_errors():
    with pytest.raises(ValueError, match="unbounded"):
        count_plants(ENDLESS)
    with pytest.raises(ValueError, match="unbounded"):
        list(tiles_in_region(ENDLESS))
    for bad in ((0, 0, -1, 1), (0, 0, 1), (0, 0, float("nan"), 1), (0, 0, 1, 2 * MAX_ABS_COORD)):
        with pytest.raises(ValueError, match="region"):
            count_plants(MIXED, bad)
    c = count_plants(ENDLESS, (1000, 1000, 1100, 1050))
    assert sum(c.values()) > 0


# ---------------------------------------------------------------- coordinates


@settings(max_examples=12, deadline=None)
@given(st.integers(-10**6, 10**6), st.integers(-10**6, 10**6))
def test_far_tiles_work_and_are_deterministic(tx, tz):
    a = plants_in_tile(ENDLESS, tx, tz)
    b = plants_in_tile(ENDLESS, tx, tz)
    assert digest(a) == digest(b)
    assert len(a) > 1000
    ts = ENDLESS.tile_size
    x, z = a.positions[:, 0].astype(np.float64), a.positions[:, 2].astype(np.float64)
    slack = 2 * np.spacing(np.float32((max(abs(tx), abs(tz)) + 1) * ts))  # float32 resolution out there
    assert np.all((x >= tx * ts - slack) & (x <= (tx + 1) * ts + slack))
    assert np.all((z >= tz * ts - slack) & (z <= (tz + 1) * ts + slack))
    q = decode_instances(ENDLESS, tx, tz, encode_instances(ENDLESS, tx, tz, a))
    np.testing.assert_array_equal(q.species, a.species)


@settings(max_examples=25, deadline=None)
@given(st.integers(int(MAX_ABS_COORD / 50) + 1, 10**30), st.integers(-10**6, 10**6), st.booleans())
def test_absurd_tiles_raise(big, other, swap):
    t = (other, big) if swap else (big, other)
    with pytest.raises(ValueError, match="beyond"):
        plants_in_tile(ENDLESS, *t)
    with pytest.raises(ValueError, match="beyond"):
        plants_in_tile(ENDLESS, *(-v for v in t))


def test_tile_coordinates_must_be_integers():
    for bad in ((0.5, 0), ("1", 0), (True, 0), (0, None)):
        with pytest.raises(ValueError, match="integer"):
            plants_in_tile(ENDLESS, *bad)
    assert len(plants_in_tile(ENDLESS, np.int64(3), np.int32(-2))) > 0


# ---------------------------------------------------------------- calibration


@pytest.mark.parametrize("k", [5, 13])  # rho = 0.5 and 0.9
def test_survival_table(k):
    """Monte-Carlo re-estimate of S(rho): one candidate among its 8 neighbours."""
    rho = float(P._RHO[k])
    rng = np.random.default_rng(k)
    n = 400_000
    c = rng.random((n, 2))
    near = np.zeros(n)
    for dx, dz in P._OFFSETS:
        q = rng.random((n, 2)) + (dx, dz)
        near += ((q - c) ** 2).sum(1) < rho * rho
    assert abs(np.mean(1 / (1 + near)) - P._SURVIVAL[k]) < 0.002


# ---------------------------------------------------------------- landscape


def test_clearings_hold_no_plants_but_the_edge_band():
    """In mixed-300's clearings (clearing noise below threshold - edge) no
    plant stands; "outside" rules keep out of the whole clearing, "forest"
    rules fringe it within the band around its border."""
    c = P.clearing_value(MIXED, *(np.asarray(v) for v in (0.0, 0.0)))
    assert c.shape == ()
    _, threshold, edge = MIXED.clearings
    p = plants_in_region(MIXED, MIXED.extent)
    x, z = (p.positions[:, k].astype(np.float64) for k in (0, 2))
    cv = P.clearing_value(MIXED, x, z)
    assert np.all(cv >= threshold - edge - 1e-9)
    for i, rule in enumerate(MIXED.species):
        mine = cv[p.species == i]
        assert mine.size > 0, rule
        if rule.clearing == "outside":
            assert np.all(mine >= threshold)
        elif rule.clearing == "forest":
            assert np.any(mine < threshold)  # the fringe inside the clearing's border
        elif rule.clearing == "edge":
            assert np.all(np.abs(mine - threshold) <= edge + 1e-9)
    # the clearings are real: open ground over a good share of the world
    g = np.arange(-148.0, 150.0, 4.0)
    gx, gz = np.meshgrid(g, g)
    share = np.mean(P.clearing_value(MIXED, gx, gz) < threshold - edge)
    assert 0.05 < share < 0.3, share


def test_no_plant_below_the_water_level():
    w = MIXED
    assert w.water_level is not None and w.terrain.basins
    p = plants_in_region(w, w.extent)
    assert p.positions[:, 1].min() >= np.float32(w.water_level)
    # there is a lake: ground under water inside the basin, and it is bare
    bx, bz, radius, _ = w.terrain.basins[0]
    g = np.arange(-radius, radius, 2.0)
    gx, gz = np.meshgrid(bx + g, bz + g)
    wet = height(w, gx, gz) < w.water_level
    assert wet.mean() > 0.15
    lake = plants_in_region(w, (bx - 10, bz - 10, bx + 10, bz + 10))
    assert len(lake) == 0


def test_moisture_and_elevation_ranges_hold():
    p = plants_in_region(MIXED, (-150.0, -150.0, 0.0, 0.0))
    x, z = (p.positions[:, k].astype(np.float64) for k in (0, 2))
    m = P.moisture_value(MIXED, x, z)
    assert abs(np.mean(P.moisture_value(MIXED, *np.random.default_rng(1).uniform(-3000, 3000, (2, 20000))))
               - 0.5) < 0.08
    for i, rule in enumerate(MIXED.species):
        sel = p.species == i
        lo, hi = rule.moisture
        assert np.all((m[sel] >= lo) & (m[sel] <= hi)), rule.species
        y = p.positions[sel, 1]
        assert np.all((y >= rule.elevation[0] - 1e-3) & (y <= rule.elevation[1] + 1e-3)), rule.species


def test_landscape_filters_bind_and_stay_seamless():
    """Clearings, moisture and water are filters, pure functions of the
    position: a tile's plants are the same alone or within a region."""
    base = dataclasses.replace(MIXED, name="plain", clearings=None, water_level=None,
                               species=tuple(dataclasses.replace(r, clearing="any", moisture=(0.0, 1.0))
                                             for r in MIXED.species))
    region = (-100.0, -50.0, 0.0, 50.0)
    plain = plants_in_region(base, region)
    land = plants_in_region(MIXED, region)
    assert len(land) < len(plain)
    key = lambda p, i: set(map(tuple, p.positions[p.species == i][:, [0, 2]].tolist()))
    # The top rank answers to no other rule: its plants only lose some. (Lower
    # ranks may gain where a filtered higher plant no longer stands.)
    top = precedence(MIXED)[0]
    assert key(land, top) < key(plain, top)
    tiles = block(MIXED, [(tx, tz) for tz in (-1, 0) for tx in (-2, -1)])
    assert all(key(tiles, i) == key(land, i) for i in range(len(MIXED.species)))


def _cylinders(world, p):
    """Bounding trunk cylinders of plants: (height, radius), metres."""
    from shared.plant.species import get_species
    sp = [get_species(r.species) for r in world.species]
    tall = np.array([s.height * (1 + s.height_var) for s in sp])[p.species] * p.scale
    return tall, np.array([s.trunk_ratio for s in sp])[p.species] * tall


@pytest.mark.parametrize("name", sorted(BUILTIN_WORLDS))
def test_camera_paths_keep_clear_of_every_plant(name):
    """Every keyframe and sampled point of a built-in path keeps 1 m from the
    trunk cylinder (species height and trunk radius, times the plant's
    scale, from its ground) of every plant."""
    from client.camera_path import CameraPath
    world = BUILTIN_WORLDS[name]
    path = CameraPath.load(name)
    k = len(path.positions) - 1
    ts = np.concatenate([np.linspace(0, 1, 150 * k + 1), np.arange(k + 1) / k])
    pts = np.array([path.camera(world, t).position for t in ts])
    clear = 1.0
    size = world.tile_size
    cells = np.floor(pts[:, [0, 2]] / size).astype(np.int64)
    tiles = {tuple(c + d) for c in np.unique(cells, axis=0) for d in ((-1, -1), (-1, 0), (-1, 1), (0, -1),
                                                                      (0, 0), (0, 1), (1, -1), (1, 0), (1, 1))}
    checked = 0
    for tx, tz in sorted(tiles):
        near = np.flatnonzero((pts[:, 0] > tx * size - 5) & (pts[:, 0] < (tx + 1) * size + 5)
                              & (pts[:, 2] > tz * size - 5) & (pts[:, 2] < (tz + 1) * size + 5))
        if near.size == 0:
            continue
        p = plants_in_tile(world, tx, tz)
        if len(p) == 0:
            continue
        tall, radius = _cylinders(world, p)
        xz = p.positions[:, [0, 2]].astype(np.float64)
        hits = cKDTree(xz).query_ball_point(pts[near][:, [0, 2]], float(radius.max()) + clear)
        for i, js in zip(near, hits):
            if not js:
                continue
            js = np.array(js)
            d = np.hypot(*(xz[js] - pts[i, [0, 2]]).T)
            base = p.positions[js, 1]
            inside = (d < radius[js] + clear) & (pts[i, 1] > base - clear) & (pts[i, 1] < base + tall[js] + clear)
            assert not inside.any(), (name, ts[i], pts[i], world.species[p.species[js[inside][0]]].species)
            checked += len(js)
    assert checked > 0 or name in ("forest-1000", "endless")  # high paths meet no plant at all
