import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from shared.world.tiles import (
    FAR,
    HORIZON,
    MAX_LEVEL,
    MIDDLE,
    NEAR,
    CameraView,
    LodConfig,
    Selection,
    TileKey,
    select_tiles,
)

TS = 50.0
NO_CULL = LodConfig(frustum_cull=False)
# the default has no MIDDLE ring (middle_distance = near_distance + band) and hardly a FAR one
# (slices from 50 m): the tests of the four classes' mechanics give it both
RINGS = LodConfig(frustum_cull=False, middle_distance=75.0, slice_texel_px=2.9)


def cam(x=0.3, y=1.7, z=0.7, d=(1.0, 0.0, 0.0), **kw):
    return CameraView((x, y, z), d, **kw)


def column_distance(c: CameraView, px, pz, config=LodConfig()):
    """Distance from the eye to the column (px, pz) x height_range, as select_tiles measures it."""
    lo, hi = config.height_range
    dy = max(lo - c.position[1], c.position[1] - hi, 0.0)
    return np.sqrt((px - c.position[0]) ** 2 + (pz - c.position[2]) ** 2 + dy**2)


def coverage_counts(sel: Selection, px: np.ndarray, pz: np.ndarray) -> np.ndarray:
    """(N,) number of selected tiles containing each ground point."""
    n = np.zeros(px.shape, np.int64)
    for key, _, _ in sel.tiles:
        x0, z0, x1, z1 = key.bounds(sel.tile_size)
        n += (px >= x0) & (px < x1) & (pz >= z0) & (pz < z1)
    return n


def grid_counts(sel: Selection, x0, z0, step, n):
    """Counts on the regular grid x0 + i * step (n x n), by slicing per tile (fast for big grids)."""
    count = np.zeros((n, n), np.int64)
    for key, _, _ in sel.tiles:
        a, b, c, d = key.bounds(sel.tile_size)
        i0, i1 = (max(0, math.ceil((v - x0) / step)) for v in (a, c))
        j0, j1 = (max(0, math.ceil((v - z0) / step)) for v in (b, d))
        count[j0:j1, i0:i1] += 1
    gx = x0 + step * np.arange(n)
    gz = z0 + step * np.arange(n)
    return count, *np.meshgrid(gx, gz)


def assert_no_ancestor_pairs(sel: Selection):
    keys = set(sel.classes)
    assert len(keys) == len(sel.tiles)
    for key in keys:
        k = key
        while k.level < MAX_LEVEL:
            k = k.parent()
            assert k not in keys, f"{key} and its ancestor {k} both selected"


# --- keys ---------------------------------------------------------------------------------

keys = st.builds(
    lambda level, fx, fz: TileKey(level, int(fx * (2**31 >> level)), int(fz * (2**31 >> level))),
    st.integers(0, MAX_LEVEL), st.floats(-1, 0.999), st.floats(-1, 0.999))


@given(keys)
def test_parent_children_invariants(key):
    if key.level > 0:
        kids = key.children()
        assert len(set(kids)) == 4
        x0, z0, x1, z1 = key.bounds(TS)
        area = 0.0
        for kid in kids:
            assert kid.parent() == key and key.contains(kid) and not kid.contains(key)
            a, b, c, d = kid.bounds(TS)
            assert x0 <= a < c <= x1 and z0 <= b < d <= z1
            area += (c - a) * (d - b)
        assert area == pytest.approx((x1 - x0) * (z1 - z0))
    if key.level < MAX_LEVEL:
        p = key.parent()
        assert p.contains(key) and key in p.children()
        a, b, c, d = p.bounds(TS)
        x0, z0, x1, z1 = key.bounds(TS)
        assert a <= x0 < x1 <= c and b <= z0 < z1 <= d
    assert key.contains(key) and hash(key) == hash(TileKey(*key))


def test_bounds_and_base_tiles():
    assert TileKey(0, 0, 0).bounds(50) == (0, 0, 50, 50)
    assert TileKey(2, -1, 3).bounds(10) == (-40, 120, 0, 160)
    base = list(TileKey(2, -1, 3).base_tiles())
    assert len(set(base)) == 16 and all(b.level == 0 and TileKey(2, -1, 3).contains(b) for b in base)
    assert {b.parent().parent() for b in base} == {TileKey(2, -1, 3)}
    assert not TileKey(1, 0, 0).contains(TileKey(0, 2, 0))
    assert sorted([TileKey(1, 0, 0), TileKey(0, 5, 5), TileKey(0, -1, 2)])[0] == TileKey(0, -1, 2)
    with pytest.raises(ValueError):
        TileKey(0, 0, 0).children()
    with pytest.raises(ValueError):
        TileKey(MAX_LEVEL, 0, 0).parent()


@pytest.mark.parametrize("args, word", [((-1, 0, 0), "level"), ((MAX_LEVEL + 1, 0, 0), "level"),
                                        ((0, 2**31, 0), "x"), ((3, 0, -(2**28) - 1), "z"),
                                        ((0, 1.5, 0), "x"), ((0, 0, "a"), "z")])
def test_bad_keys(args, word):
    with pytest.raises(ValueError, match=word):
        TileKey(*args)


def test_geometric_errors_grow_with_class_and_level():
    cfg = LodConfig()
    for level in range(6):
        e = [cfg.geometric_error(c, level, TS) for c in (NEAR, MIDDLE, FAR, HORIZON)]
        assert e[0] == 0 and e == sorted(e)
        assert cfg.geometric_error(FAR, level + 1, TS) == 2 * cfg.geometric_error(FAR, level, TS)


# --- selection ----------------------------------------------------------------------------

@pytest.mark.parametrize("extent", [None, (-400.0, -900.0, 2100.0, 1300.0)])
def test_no_overlap_and_full_coverage(extent):
    c = cam(123.4, 1.7, -56.7, d=(0.3, -0.1, 1.0))
    sel = select_tiles(c, TS, extent, NO_CULL)
    radius = NO_CULL.horizon_distance
    step, n = 6.1, 1100  # 6.7 km square, ~1.2 M sample points
    x0, z0 = c.position[0] - 3350.3, c.position[2] - 3350.7
    count, gx, gz = grid_counts(sel, x0, z0, step, n)
    assert count.max() == 1, "overlapping tiles"
    inside = column_distance(c, gx, gz) < radius - 1e-6
    if extent is not None:
        inside &= (gx >= extent[0]) & (gx < extent[2]) & (gz >= extent[1]) & (gz < extent[3])
        for key, _, _ in sel.tiles:
            a, b, cc, d = key.bounds(TS)
            assert a < extent[2] and cc > extent[0] and b < extent[3] and d > extent[1]
    assert inside.sum() > 1000 and np.all(count[inside] == 1), "gap in the visible disc"
    assert_no_ancestor_pairs(sel)
    assert all(d <= radius for _, _, d in sel.tiles)


def test_nearest_first_and_classes_monotone():
    sel = select_tiles(cam(), TS, None, RINGS)
    dist = [d for _, _, d in sel.tiles]
    assert dist == sorted(dist)
    lods = [lod for _, lod, _ in sel.tiles]
    assert lods == sorted(lods) and set(lods) == {NEAR, MIDDLE, FAR, HORIZON}
    assert all(k.level == 0 for k, lod, _ in sel.tiles if lod <= MIDDLE)
    # coarse tiles far off: the level grows with distance
    assert max(k.level for k, _, _ in sel.tiles) >= 3


def test_near_tiles_within_band():
    cfg = LodConfig(frustum_cull=False)
    c = cam(17.0, 1.7, -3.0)
    sel = select_tiles(c, TS, None, cfg)
    reach = cfg.near_distance + cfg.band
    near = [k for k, lod, _ in sel.tiles if lod == NEAR]
    assert near
    for k in near:
        x0, z0, x1, z1 = k.bounds(TS)
        assert column_distance(c, (x0 + x1) / 2, (z0 + z1) / 2) <= reach + math.hypot(TS, TS)
    for k, lod, d in sel.tiles:  # and every base tile reaching the band is NEAR
        assert (lod == NEAR) == (d <= reach)
        if d < cfg.middle_distance:
            assert k.level == 0 and lod in (NEAR, MIDDLE)


@pytest.mark.parametrize("boundary", ["near", "middle", "far"])
def test_hysteresis_holds_classes_under_jitter(boundary):
    cfg = LodConfig(frustum_cull=False)
    b = dict(zip(["near", "middle", "far"], cfg.boundaries_for(cam().focal_px, TS)))[boundary]
    x = math.ceil(b / 100) * 100 - b  # a tile edge (levels 0 and 1) lies exactly b ahead
    path = [x + 0.5 * (-1) ** i for i in range(8)]

    def changed(prev, cur):
        return {k for k in set(prev.classes) & set(cur.classes) if prev.classes[k] != cur.classes[k]}

    fresh = [select_tiles(cam(px, 1.7, 25.0), TS, None, cfg) for px in path]
    assert any(changed(a, b) for a, b in zip(fresh, fresh[1:])), "jitter should cross the boundary"
    sel = select_tiles(cam(x, 1.7, 25.0), TS, None, cfg)
    for px in path:
        nxt = select_tiles(cam(px, 1.7, 25.0), TS, None, cfg, previous=sel)
        assert set(nxt.classes) == set(sel.classes) and not changed(sel, nxt)
        sel = nxt


def test_hysteresis_holds_the_quadtree_at_the_sse_threshold():
    cfg = LodConfig(frustum_cull=False)
    # distance at which a level-1 FAR tile's screen-space error equals the threshold
    d_star = cfg.geometric_error(FAR, 1, TS) * cam().focal_px / cfg.sse_threshold
    x = math.ceil(d_star / 100) * 100 - d_star
    path = [x + 0.5 * (-1) ** i for i in range(6)]
    fresh = [set(select_tiles(cam(px, 1.7, 25.0), TS, None, cfg).classes) for px in path]
    assert any(a != b for a, b in zip(fresh, fresh[1:])), "jitter should split/merge a tile"
    for start in (x - 0.5, x + 0.5):  # start merged, then split: both must hold
        sel = select_tiles(cam(start, 1.7, 25.0), TS, None, cfg)
        for px in path:
            nxt = select_tiles(cam(px, 1.7, 25.0), TS, None, cfg, previous=sel)
            assert set(nxt.classes) == set(sel.classes)
            sel = nxt


def test_hysteresis_lets_go_past_the_margin():
    cfg = RINGS
    first = select_tiles(cam(55.0, 1.7, 25.0), TS, None, cfg)  # tile (0, 2, 0) is exactly 45 m ahead
    key = TileKey(0, 2, 0)
    assert first.classes[key] == NEAR
    held = select_tiles(cam(51.0, 1.7, 25.0), TS, None, cfg, previous=first)  # 49 m < 45 * 1.1
    assert held.classes[key] == NEAR
    gone = select_tiles(cam(50.0, 1.7, 25.0), TS, None, cfg, previous=held)  # 50 m > 49.5 m
    assert gone.classes[key] == MIDDLE


def test_frustum_culling_drops_tiles_behind():
    c = cam(10.0, 1.7, 20.0, d=(1.0, 0.0, 0.0))
    culled = select_tiles(c, TS, None, LodConfig())
    full = select_tiles(c, TS, None, NO_CULL)
    assert len(culled.tiles) < 0.6 * len(full.tiles)
    cfg = LodConfig()
    for k, _, d in culled.tiles:
        if d > cfg.near_distance:
            assert k.bounds(TS)[2] > c.position[0], f"{k} lies behind the camera"
    behind = [k for k, _, d in full.tiles if k.bounds(TS)[2] <= c.position[0] and d > cfg.near_distance]
    assert behind and not set(behind) & set(culled.classes)
    kept_near = {k for k, _, d in full.tiles if d <= cfg.near_distance}
    assert kept_near and kept_near <= set(culled.classes)
    assert any(k.bounds(TS)[2] <= c.position[0] for k in kept_near)  # near tiles behind survive


def test_unbounded_tile_count_does_not_depend_on_position():
    counts = []
    for x in (0.0, 1e4, 1e6):
        c = cam(x + 0.3, 1.7, 0.7, d=(1.0, -0.05, 0.4))
        counts.append(len(select_tiles(c, TS, None, LodConfig()).tiles))
    assert max(counts) <= 1.1 * min(counts), counts
    assert max(counts) < 2000


def test_outside_finite_extent_selects_nothing():
    sel = select_tiles(cam(1e6, 1.7, 0.0), TS, (0, 0, 1000, 1000))
    assert sel.tiles == [] and sel.classes == {}


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-1e6, 1e6), y=st.floats(-50, 800), z=st.floats(-1e6, 1e6),
       d=st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 0.1),
       fov=st.floats(5, 150), w=st.integers(64, 4096), h=st.integers(64, 4096), far=st.floats(20, 5000),
       ts=st.sampled_from([20.0, 50.0, 128.0]), bounded=st.booleans(), seed=st.integers(0, 2**16))
def test_random_cameras_give_valid_selections(x, y, z, d, fov, w, h, far, ts, bounded, seed):
    c = CameraView((x, y, z), d, fov_y=fov, viewport=(w, h), far=far)
    cfg = LodConfig()
    extent = (x - 700.0, z - 300.0, x + 1500.0, z + 900.0) if bounded else None
    sel = select_tiles(c, ts, extent, cfg)
    radius = min(cfg.horizon_distance, far)
    dist = [t[2] for t in sel.tiles]
    lods = [t[1] for t in sel.tiles]
    assert dist == sorted(dist) and lods == sorted(lods) and all(v <= radius for v in dist)
    assert_no_ancestor_pairs(sel)
    assert all(k.level == 0 for k, lod, _ in sel.tiles if lod <= MIDDLE)
    # every sampled point of a tile box that is in view and in range lies on exactly one tile
    rng = np.random.default_rng(seed)
    r = radius * np.sqrt(rng.uniform(0, 1, 3000))
    a = rng.uniform(0, 2 * np.pi, 3000)
    px, pz = x + r * np.cos(a), z + r * np.sin(a)
    py = rng.uniform(*cfg.height_range, 3000)
    rel = np.stack([px, py, pz], 1) - c.position
    in_view = np.all(rel @ c.frustum_planes().T > 1e-6, axis=1) & (np.linalg.norm(rel, axis=1) < radius)
    if extent is not None:
        in_view &= (px >= extent[0]) & (px < extent[2]) & (pz >= extent[1]) & (pz < extent[3])
    n = coverage_counts(sel, px, pz)
    assert n.max(initial=0) <= 1 and np.all(n[in_view] == 1)


def test_previous_selection_is_reused_consistently():
    cfg = LodConfig()
    sel = None
    for i in range(30):  # a short walk; each frame a valid tiling
        sel = select_tiles(cam(3.0 * i, 1.7, 0.5 * i, d=(1, 0, 0.2)), TS, None, cfg, previous=sel)
        assert_no_ancestor_pairs(sel)
    with pytest.raises(ValueError, match="previous"):
        select_tiles(cam(), 64.0, None, cfg, previous=sel)


@pytest.mark.parametrize("kw, word", [
    (dict(position=(np.nan, 0, 0)), "position"), (dict(position=(0, np.inf, 0)), "position"),
    (dict(position=(2e7, 0, 0)), "position"), (dict(position=(0, 0)), "position"),
    (dict(direction=(0, 0, 0)), "direction"), (dict(direction=(1, np.nan, 0)), "direction"),
    (dict(fov_y=0), "fov_y"), (dict(fov_y=180), "fov_y"), (dict(fov_y=np.nan), "fov_y"),
    (dict(viewport=(0, 100)), "viewport"), (dict(viewport=(100,)), "viewport"),
    (dict(viewport=(1.5, 100)), "viewport"), (dict(far=0), "far"), (dict(far=np.inf), "far"),
])
def test_bad_camera(kw, word):
    args = dict(position=(0, 1.7, 0), direction=(1, 0, 0)) | kw
    with pytest.raises(ValueError, match=word):
        CameraView(**args)


def test_bad_arguments():
    with pytest.raises(ValueError, match="tile_size"):
        select_tiles(cam(), 0.0)
    with pytest.raises(ValueError, match="tile_size"):
        select_tiles(cam(), float("nan"))
    with pytest.raises(ValueError, match="tile_size"):
        select_tiles(cam(), 0.05)
    with pytest.raises(ValueError, match="extent"):
        select_tiles(cam(), TS, (10, 0, 0, 10))
    with pytest.raises(ValueError, match="camera"):
        select_tiles((0, 0, 0), TS)
    with pytest.raises(ValueError, match="hysteresis"):
        LodConfig(hysteresis=0.7)
    with pytest.raises(ValueError, match="middle_distance"):
        LodConfig(middle_distance=20.0)
    with pytest.raises(ValueError, match="height_range"):
        LodConfig(height_range=(5.0, -5.0))


def test_slice_switch_follows_the_resolution_and_crossfades():
    cfg = LodConfig(frustum_cull=False)
    lo_res, hi_res = cam(viewport=(1024, 768)), cam(viewport=(2048, 1536))
    b_lo, b_hi = cfg.far_boundary(lo_res.focal_px, TS), cfg.far_boundary(hi_res.focal_px, TS)
    # a level-0 slice texel (TS / horizon_texels) covers slice_texel_px pixels at the boundary,
    # whose crossfade band never begins inside the middle ring, and which is never beyond far_distance
    texel = TS / cfg.horizon_texels
    assert texel * hi_res.focal_px / b_hi == pytest.approx(cfg.slice_texel_px)
    lowest = cfg.middle_distance / (1 - cfg.slice_fade / 2)
    assert b_lo == pytest.approx(max(texel * lo_res.focal_px / cfg.slice_texel_px, lowest))
    assert cfg.far_boundary(1.0, TS) == pytest.approx(lowest)
    assert cfg.far_boundary(1.0, TS) * (1 - cfg.slice_fade / 2) == pytest.approx(cfg.middle_distance)
    assert cfg.far_boundary(1e6, TS) == cfg.far_distance
    # one pixel a texel (the stricter setting) puts the slices twice as far as two pixels
    one, two = LodConfig(slice_texel_px=1.0), LodConfig(slice_texel_px=2.0)
    assert one.far_boundary(hi_res.focal_px, TS) == pytest.approx(2 * two.far_boundary(hi_res.focal_px, TS))
    for vp, b in (((1024, 768), b_lo), ((2048, 1536), b_hi)):
        # the eye where a tile's near side lies at the boundary: the band is narrower than a tile
        c = cam(x=np.ceil(b / TS) * TS - b, viewport=vp)
        sel = select_tiles(c, TS, None, cfg)
        w = cfg.slice_fade * b
        for k, lod, d in sel.tiles:
            if d > b + w:
                assert lod == HORIZON, (k, lod, d, b)
            elif cfg.middle_distance * (1 + cfg.hysteresis) < d < b - w:
                assert lod == FAR, (k, lod, d, b)
        kinds = {}
        for k, lod, kind, d in sel.streamed():
            kinds.setdefault(k, []).append(kind)
        lo, hi = b - w / 2, b + w / 2
        assert sel.sliced
        for k, lod, d in sel.tiles:
            x0, z0, x1, z1 = k.bounds(TS)
            far = max(math.hypot(x - c.position[0], z - c.position[2]) for x in (x0, x1) for z in (z0, z1))
            meets = d <= hi and far > lo  # the eye is inside height_range: no height offset
            # the band's tiles are base tiles, streamed as their plants and their slices
            assert (k in sel.sliced) == meets, (k, d, far, b)
            if meets:
                assert k.level == 0 and sorted(kinds[k]) == ["horizon", "instances"]
            elif d > hi:
                assert kinds[k] == ["horizon"]
        for k, f in sel.fades.items():  # a coarser tile inside the band: its far tile and its slices
            assert k.level > 0 and 0 < f < 1 and sorted(kinds[k]) == ["far", "horizon"]
        fade = cfg.slice_fade_t([b - w, b, b + w], c.focal_px, TS)
        assert fade[0] == 0.0 and fade[1] == pytest.approx(0.5) and fade[2] == 1.0


@pytest.mark.parametrize("kw, word", [
    (dict(cloud_switch_px=(60.0, 200.0)), "cloud_switch_px"), (dict(cloud_switch_px=(100.0, 95.0)), "cloud_switch_px"),
    (dict(cloud_fade=0.0), "cloud_fade"), (dict(horizon_texels=4), "horizon_texels"),
    (dict(horizon_texels=128.0), "horizon_texels"), (dict(slice_fade=1.5), "slice_fade"),
    (dict(slice_texel_px=0.0), "slice_texel_px"),
    (dict(cloud_fade_s=-0.1), "cloud_fade_s"), (dict(slice_fade_s=float("nan")), "slice_fade_s"),
    (dict(slice_fade_s=20.0), "slice_fade_s"),
    (dict(plant_near=40.0), "plant_near"), (dict(min_pixels=-1.0), "min_pixels"),
])
def test_bad_lod_settings_name_the_field(kw, word):
    with pytest.raises(ValueError, match=word):
        LodConfig(**kw)


def test_lod_config_round_trips_and_rejects_unknown_fields():
    cfg = LodConfig(cloud_switch_px=(300.0, 100.0), horizon_texels=256)
    assert LodConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown LOD config fields"):
        LodConfig.from_dict({**cfg.to_dict(), "warp": 9})
