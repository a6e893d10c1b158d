"""World spec (ids, files, validation) and the procedural terrain."""
import dataclasses
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from shared.world import terrain
from shared.world.spec import (
    BUILTIN_WORLDS,
    DEFAULT_WORLD,
    MAX_SPECIES,
    SpeciesRule,
    TerrainSpec,
    WorldSpec,
    load_world,
)


def small_world(**kw) -> WorldSpec:
    base = dict(name="t", seed=7, extent=(-100, -100, 100, 100),
                species=(SpeciesRule("oak", 80, 4.0, mask=(60, 0.5, False)),))
    base.update(kw)
    return WorldSpec(**base)


# ---------------------------------------------------------------- spec


def test_builtin_worlds():
    assert DEFAULT_WORLD == "mixed-300"
    assert set(BUILTIN_WORLDS) >= {"mixed-300", "forest-1000", "small-forest-300", "endless"}
    for name, w in BUILTIN_WORLDS.items():
        assert w.name == name
        if w.extent is not None:
            x0, z0, x1, z1 = w.extent
            assert x0 == -x1 and z0 == -z1, "extents are centred on the origin"
    assert BUILTIN_WORLDS["mixed-300"].extent == (-150, -150, 150, 150)
    assert BUILTIN_WORLDS["forest-1000"].extent == (-500, -500, 500, 500)
    assert BUILTIN_WORLDS["endless"].extent is None
    # endless has the mixed-300 plant mix
    assert BUILTIN_WORLDS["endless"].species == BUILTIN_WORLDS["mixed-300"].species
    assert len({w.id for w in BUILTIN_WORLDS.values()}) == len(BUILTIN_WORLDS)


def test_id_is_stable():
    # Hard-coded: the id names caches and network messages, so it must not
    # drift between versions, processes or machines.
    assert small_world().id == "a35a6baed19bf60a"
    # ints and floats, -0.0 and 0.0 are the same world
    a = small_world(extent=(-100.0, -100.0, 100.0, 100.0), tile_size=50)
    b = small_world(extent=(-100, -100, 100, 100), tile_size=50.0)
    assert a.id == b.id == small_world().id
    w0 = small_world(terrain=TerrainSpec(amplitude=0.0))
    w1 = small_world(terrain=TerrainSpec(amplitude=-0.0))
    assert w0.id == w1.id
    assert len(small_world().id) == 16 and int(small_world().id, 16) >= 0


def _variants():
    w = small_world()
    r = w.species[0]
    t = w.terrain
    yield dataclasses.replace(w, name="u")
    yield dataclasses.replace(w, seed=8)
    yield dataclasses.replace(w, extent=(-100, -100, 100, 101))
    yield dataclasses.replace(w, extent=None)
    yield dataclasses.replace(w, tile_size=64)
    for f, v in (("amplitude", 11), ("wavelength", 201), ("octaves", 5), ("lacunarity", 2.1), ("gain", 0.6)):
        yield dataclasses.replace(w, terrain=dataclasses.replace(t, **{f: v}))
    for f, v in (("species", "spruce"), ("density", 81), ("min_distance", 4.1), ("scale", (0.8, 1.3)),
                 ("elevation", (-5, 100)), ("max_slope", 40), ("mask", None), ("mask", (61, 0.5, False)),
                 ("mask", (60, 0.4, False)), ("mask", (60, 0.5, True))):
        yield dataclasses.replace(w, species=(dataclasses.replace(r, **{f: v}),))
    yield dataclasses.replace(w, species=())
    yield dataclasses.replace(w, species=(r, r))
    yield dataclasses.replace(w, terrain=dataclasses.replace(t, basins=((0, 0, 30, 5),)))
    yield dataclasses.replace(w, terrain=dataclasses.replace(t, basins=((0, 0, 30, 6),)))
    yield dataclasses.replace(w, water_level=-3.0)
    yield dataclasses.replace(w, moisture_scale=300.0)
    yield dataclasses.replace(w, clearings=(100.0, 0.2, 0.05))
    yield dataclasses.replace(w, species=(dataclasses.replace(r, moisture=(0.2, 1.0)),))
    yield dataclasses.replace(w, species=(dataclasses.replace(r, clearing="outside"),))


def test_id_changes_with_any_field():
    ids = [small_world().id] + [v.id for v in _variants()]
    assert len(set(ids)) == len(ids)


def test_hash_follows_the_fields_across_processes():
    w = small_world()
    assert {w: 1}[WorldSpec.from_json(w.to_json())] == 1
    assert len({hash(v) for v in _variants()} | {hash(w)}) > 1
    # The hash is cached on the instance; a world pickled in one process
    # (str hash seed 1) must hash afresh in another (seed 2).
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[3])}
    dump = ("import pickle, sys; from shared.world.spec import BUILTIN_WORLDS as B; "
            "w = B['mixed-300']; hash(w); sys.stdout.buffer.write(pickle.dumps(w))")
    load = ("import pickle, sys; from shared.world.spec import BUILTIN_WORLDS as B; "
            "w = pickle.loads(sys.stdin.buffer.read()); print(hash(w) == hash(B['mixed-300']), {w: 1}[B['mixed-300']])")
    blob = subprocess.run([sys.executable, "-c", dump], env={**env, "PYTHONHASHSEED": "1"},
                          capture_output=True, check=True).stdout
    out = subprocess.run([sys.executable, "-c", load], env={**env, "PYTHONHASHSEED": "2"}, input=blob,
                         capture_output=True, check=True).stdout
    assert out.split() == [b"True", b"1"]


@pytest.mark.parametrize("name", sorted(BUILTIN_WORLDS))
def test_json_round_trip(name):
    w = BUILTIN_WORLDS[name]
    text = w.to_json()
    assert json.loads(text) == w.to_dict()
    back = WorldSpec.from_json(text)
    assert back == w and back.id == w.id
    assert WorldSpec.from_dict(json.loads(w.to_json(indent=2))) == w


def test_load_world_by_name_id_and_files(tmp_path):
    w = BUILTIN_WORLDS["forest-1000"]
    assert load_world("forest-1000") is w
    assert load_world(w.id) is w
    assert load_world(w) is w
    assert load_world().name == DEFAULT_WORLD
    p = tmp_path / "w.json"
    p.write_text(small_world().to_json(indent=2))
    assert load_world(p) == small_world()
    assert load_world(str(p)) == small_world()
    toml = tmp_path / "w.toml"
    toml.write_text(
        'name = "t"\nseed = 7\nextent = [-100, -100, 100, 100]\n'
        "[[species]]\n"
        'species = "oak"\ndensity = 80\nmin_distance = 4\n'
        "mask = {scale_m = 60, threshold = 0.5, invert = false}\n"
    )
    assert load_world(toml) == small_world()
    assert load_world(toml).id == small_world().id
    unbounded = tmp_path / "u.toml"
    unbounded.write_text('name = "u"\nseed = 1\ntile_size = 64\n[terrain]\namplitude = 3.0\noctaves = 2\n')
    u = load_world(unbounded)
    assert u.extent is None and u.tile_size == 64 and u.terrain.octaves == 2 and u.species == ()


def test_load_world_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown world"):
        load_world("no-such-world")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(ValueError, match="malformed TOML"):
        load_world(bad)
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    with pytest.raises(ValueError, match="malformed"):
        load_world(bad)
    other = tmp_path / "w.yaml"
    other.write_text("name: x")
    with pytest.raises(ValueError, match="unsupported"):
        load_world(other)
    with pytest.raises(ValueError):
        load_world(42)


def _world_dict(**over):
    d = small_world().to_dict()
    for k, v in over.items():
        if k.startswith("sp_"):
            d["species"][0][k[3:]] = v
        elif k.startswith("t_"):
            d["terrain"][k[2:]] = v
        else:
            d[k] = v
    return d


@pytest.mark.parametrize("over, field", [
    (dict(sp_species="palm"), "species"),
    (dict(sp_density=-1), "density"),
    (dict(sp_density=1e9), "density"),          # beyond the packing limit for min_distance
    (dict(sp_min_distance=0), "min_distance"),
    (dict(sp_scale=[1.2, 0.8]), "scale"),
    (dict(sp_scale=[0, 1]), "scale"),
    (dict(sp_elevation=[10, -10]), "elevation"),
    (dict(sp_max_slope=95), "max_slope"),
    (dict(sp_mask=[60, 1.5, False]), "mask.threshold"),
    (dict(sp_mask=[0, 0.5, False]), "mask.scale_m"),
    (dict(sp_mask=[60, 0.5, 1]), "mask.invert"),
    (dict(sp_mask=[60, 0.5]), "mask"),
    (dict(sp_colour="red"), "colour"),
    (dict(extent=[100, -100, -100, 100]), "extent"),
    (dict(extent=[0, 0, 10]), "extent"),
    (dict(extent=[0, 0, float("inf"), 10]), "extent"),
    (dict(tile_size=0), "tile_size"),
    (dict(tile_size=-50), "tile_size"),
    (dict(tile_size=float("nan")), "tile_size"),
    (dict(seed=-1), "seed"),
    (dict(seed=1.5), "seed"),
    (dict(seed=True), "seed"),
    (dict(name=""), "name"),
    (dict(t_amplitude=float("nan")), "amplitude"),
    (dict(t_octaves=0), "octaves"),
    (dict(t_octaves=2.5), "octaves"),
    (dict(t_lacunarity=1.0), "lacunarity"),
    (dict(t_gain=0), "gain"),
    (dict(t_roughness=1), "roughness"),
    (dict(colour="red"), "colour"),
    (dict(sp_moisture=[0.8, 0.2]), "moisture"),
    (dict(sp_moisture=[0.0, 1.5]), "moisture"),
    (dict(sp_clearing="meadow"), "clearing"),
    (dict(sp_clearing="edge"), "species[0].clearing"),   # edge rules need the world's clearings
    (dict(water_level="low"), "water_level"),
    (dict(water_level=float("nan")), "water_level"),
    (dict(moisture_scale=0), "moisture_scale"),
    (dict(clearings=[100, 0.2]), "clearings"),
    (dict(clearings=[0, 0.2, 0.05]), "clearings.scale_m"),
    (dict(clearings=[100, 1.2, 0.05]), "clearings.threshold"),
    (dict(clearings=[100, 0.2, 0.9]), "clearings.edge"),
    (dict(t_basins=[[0, 0, 10]]), "basins"),
    (dict(t_basins=[[0, 0, 0, 5]]), "basins[0].radius"),
    (dict(t_basins=[[0, 0, 10, -5]]), "basins[0].depth"),
    (dict(t_basins=[[0, 0, 10, 5]] * 17), "basins"),
])
def test_validation_names_the_field(over, field):
    with pytest.raises(ValueError, match=re.escape(field)):
        WorldSpec.from_dict(_world_dict(**over))


def test_validation_limits():
    with pytest.raises(ValueError, match="species"):
        small_world(species=(SpeciesRule("fern", 1, 1),) * (MAX_SPECIES + 1))
    with pytest.raises(ValueError, match="missing"):
        WorldSpec.from_dict({"name": "x"})
    with pytest.raises(ValueError, match="missing"):
        SpeciesRule.from_dict({"species": "oak", "density": 1})
    # the packing limit is stated in the message, and just below it is fine
    with pytest.raises(ValueError, match="per ha"):
        SpeciesRule("oak", 300, 4.0)
    SpeciesRule("oak", 220, 4.0)


# ---------------------------------------------------------------- terrain

W = BUILTIN_WORLDS["mixed-300"]


def test_height_deterministic_and_broadcast():
    x = np.linspace(-150, 150, 7)
    z = np.linspace(-150, 150, 5)[:, None]
    h = terrain.height(W, x, z)
    assert h.shape == (5, 7) and h.dtype == np.float64
    np.testing.assert_array_equal(h, terrain.height(W, x, z))
    # the same points one by one, unaffected by any global RNG state
    np.random.seed(123)
    one = np.array([[terrain.height(W, xi, zi) for xi in x] for zi in z[:, 0]])
    np.testing.assert_array_equal(one, h)
    assert np.ndim(terrain.height(W, 1.0, 2.0)) == 0
    assert not np.all(h == h.flat[0])
    other = dataclasses.replace(W, seed=W.seed + 1)
    assert not np.allclose(terrain.height(other, x, z), h)


def test_height_bounded_by_amplitude():
    rng = np.random.default_rng(0)
    x, z = rng.uniform(-1e6, 1e6, (2, 20000))
    h = terrain.height(W, x, z)
    lo, hi = terrain.height_bounds(W)
    assert lo == -W.terrain.amplitude - sum(b[3] for b in W.terrain.basins) and hi == W.terrain.amplitude
    assert np.all((h >= lo) & (h <= hi))
    assert h.std() > 0.05 * W.terrain.amplitude
    plain = dataclasses.replace(W, terrain=dataclasses.replace(W.terrain, basins=()))
    assert np.all(np.abs(terrain.height(plain, x, z)) <= W.terrain.amplitude)


def test_normals_and_slopes_match_finite_differences():
    rng = np.random.default_rng(1)
    x, z = rng.uniform(-150, 150, (2, 500))
    # wide steps: heights are interpolated in float32 (micrometre noise)
    e = 0.05
    hx = (terrain.height(W, x + e, z) - terrain.height(W, x - e, z)) / (2 * e)
    hz = (terrain.height(W, x, z + e) - terrain.height(W, x, z - e)) / (2 * e)
    n = terrain.normal(W, x, z)
    assert n.shape == (500, 3)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    ref = np.stack([-hx, np.ones_like(hx), -hz], 1)
    ref /= np.linalg.norm(ref, axis=1, keepdims=True)
    np.testing.assert_allclose(n, ref, atol=5e-4)
    s = terrain.slope_deg(W, x, z)
    np.testing.assert_allclose(s, np.degrees(np.arccos(n[:, 1])), atol=1e-6)
    assert np.all((s >= 0) & (s < 90))


def test_flat_terrain():
    w = dataclasses.replace(W, terrain=TerrainSpec(amplitude=0.0))
    assert np.all(terrain.height(w, np.arange(5.0), 0.0) == 0)
    np.testing.assert_array_equal(terrain.normal(w, 1.0, 2.0), [0.0, 1.0, 0.0])


@pytest.mark.parametrize("level, res", [(0, 32), (1, 8), (3, 4)])
def test_terrain_tile_mesh(level, res):
    pos, nor, tri = terrain.terrain_tile_mesh(W, 1, -2, level=level, resolution=res)
    size = W.tile_size * 2 ** level
    assert pos.shape == ((res + 1) ** 2, 3) and pos.dtype == np.float32
    assert nor.shape == pos.shape and nor.dtype == np.float32
    assert tri.shape == (2 * res * res, 3) and tri.dtype == np.uint32
    assert tri.max() == pos.shape[0] - 1
    np.testing.assert_allclose(pos[:, 0].min(), size, atol=1e-4)
    np.testing.assert_allclose(pos[:, 0].max(), 2 * size, atol=1e-4)
    np.testing.assert_allclose(pos[:, 2].min(), -2 * size, atol=1e-4)
    np.testing.assert_allclose(pos[:, 2].max(), -size, atol=1e-4)
    np.testing.assert_allclose(pos[:, 1], terrain.height(W, pos[:, 0], pos[:, 2]), atol=1e-4)
    # counter-clockwise seen from +Y: every face normal points up
    a, b, c = (pos[tri[:, k]].astype(np.float64) for k in range(3))
    fn = np.cross(b - a, c - a)
    assert np.all(fn[:, 1] > 0)
    np.testing.assert_allclose(np.linalg.norm(nor, axis=1), 1.0, atol=1e-5)


def test_terrain_tiles_share_edges():
    p0, _, _ = terrain.terrain_tile_mesh(W, 0, 0, resolution=16)
    p1, _, _ = terrain.terrain_tile_mesh(W, 1, 0, resolution=16)
    g0 = p0.reshape(17, 17, 3)
    g1 = p1.reshape(17, 17, 3)
    np.testing.assert_array_equal(g0[:, -1], g1[:, 0])


def test_terrain_tile_mesh_rejects():
    for kw in (dict(level=-1), dict(resolution=0), dict(level=1.5)):
        with pytest.raises(ValueError):
            terrain.terrain_tile_mesh(W, 0, 0, **kw)
    with pytest.raises(ValueError, match="beyond"):
        terrain.terrain_tile_mesh(W, 10**9, 0)


@settings(max_examples=30, deadline=None)
@given(st.floats(-1e8, 1e8), st.floats(-1e8, 1e8))
def test_height_anywhere_is_finite_and_deterministic(x, z):
    h = terrain.height(W, x, z)
    lo, hi = terrain.height_bounds(W)
    assert np.isfinite(h) and lo <= h <= hi
    assert terrain.height(W, np.array([x, 0.0]), np.array([z, 0.0]))[0] == h


# ---------------------------------------------------------------- landscape fields


def test_landscape_fields_round_trip_and_keep_old_ids():
    w = BUILTIN_WORLDS["mixed-300"]
    d = w.to_dict()
    assert d["water_level"] == -6.0 and d["clearings"] == list(w.clearings)
    assert d["terrain"]["basins"] == [list(b) for b in w.terrain.basins]
    assert {r.get("clearing") for r in d["species"]} >= {"outside", "forest"}
    # unset landscape fields stay out of the canonical JSON: older worlds keep their ids
    plain = small_world().to_dict()
    assert not {"water_level", "moisture_scale", "clearings"} & set(plain)
    assert "basins" not in plain["terrain"]
    assert not {"moisture", "clearing"} & set(plain["species"][0])
    assert BUILTIN_WORLDS["forest-1000"].id == "b9f0c738a44743cb"  # as before the landscape fields


def test_landscape_fields_from_toml(tmp_path):
    toml = tmp_path / "lake.toml"
    toml.write_text(
        'name = "lake"\nseed = 3\nextent = [-100, -100, 100, 100]\n'
        "water_level = -4.0\nclearings = [80, 0.2, 0.05]\nmoisture_scale = 150\n"
        "[terrain]\namplitude = 5.0\nbasins = [[10, 20, 40, 8]]\n"
        "[[species]]\n"
        'species = "hazel"\ndensity = 500\nmin_distance = 1.5\nclearing = "edge"\nmoisture = [0.3, 1.0]\n'
    )
    w = load_world(toml)
    assert w.water_level == -4.0 and w.clearings == (80.0, 0.2, 0.05) and w.moisture_scale == 150.0
    assert w.terrain.basins == ((10.0, 20.0, 40.0, 8.0),)
    assert w.species[0].clearing == "edge" and w.species[0].moisture == (0.3, 1.0)
    assert WorldSpec.from_json(w.to_json()) == w


def test_basins_carve_smooth_bowls():
    flat = dataclasses.replace(W, terrain=TerrainSpec(amplitude=0.0, basins=((10.0, -20.0, 40.0, 8.0),)))
    assert terrain.height(flat, 10.0, -20.0) == -8.0
    assert terrain.height(flat, 10.0 + 40.0, -20.0) == 0.0 and terrain.height(flat, 200.0, 0.0) == 0.0
    assert terrain.height_bounds(flat) == (-8.0, 0.0)
    r = np.linspace(0, 39, 40)
    h = terrain.height(flat, 10.0 + r, -20.0)
    assert np.all(np.diff(h) > 0)  # rising from the centre to the rim
    _, gx, gz = terrain.height_and_gradient(flat, 10.0 + r, -20.0 + 0 * r)
    e = 1e-4
    fd = (terrain.height(flat, 10.0 + r + e, -20.0) - terrain.height(flat, 10.0 + r - e, -20.0)) / (2 * e)
    np.testing.assert_allclose(gx, fd, atol=1e-6)
    np.testing.assert_allclose(gz, 0.0, atol=1e-12)
