"""The faster select_tiles (one pass for every level when the quadtree holds) and
CameraView.frustum_planes (plain floats) give bit for bit what they gave before, kept in
select_reference.py: same tiles, classes, distances and fades, frame after frame."""
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from select_reference import reference_frustum_planes, reference_select_tiles

from shared.world import tiles
from shared.world.tiles import CameraView, LodConfig, select_tiles

MIXED_EXTENT = (-150.0, -150.0, 150.0, 150.0)  # mixed-300's, 50 m tiles


def same(new, old) -> bool:
    """Equal as a client sees them: the lists, classes, fades and sliced tiles, floats compared exactly."""
    return (new.tiles == old.tiles and new.classes == old.classes and new.fades == old.fades
            and new.tile_size == old.tile_size and list(new.fades) == list(old.fades)
            and new.sliced == old.sliced)


def walk(n, step, x0=0.0, z0=0.0, viewport=(1024, 768), far=600.0, fov=60.0):
    """n cameras ``step`` metres apart along a weaving, climbing line, turning and pitching."""
    for i in range(n):
        t = i * step
        yaw = math.radians(30.0 + 50.0 * math.sin(t / 37.0))
        pitch = math.radians(-6.0 + 5.0 * math.sin(t / 23.0))
        pos = (x0 + 60.0 * math.sin(t / 90.0) + 0.3 * t, 2.0 + 40.0 * (1 + math.sin(t / 51.0)),
               z0 + 70.0 * math.cos(t / 70.0))
        d = (math.cos(pitch) * math.cos(yaw), math.sin(pitch), math.cos(pitch) * math.sin(yaw))
        yield CameraView(pos, d, fov_y=fov, viewport=viewport, far=far)


def assert_same_chain(cameras, tile_size, extent, config):
    """Both walks fed their own previous selection: equal at every frame."""
    new = old = None
    for i, c in enumerate(cameras):
        new = select_tiles(c, tile_size, extent, config, previous=new)
        old = reference_select_tiles(c, tile_size, extent, config, previous=old)
        assert same(new, old), f"frame {i}: {c}"
    return new


@pytest.mark.parametrize("step", [0.2, 1.0, 6.0, 45.0])
@pytest.mark.parametrize("extent, far, viewport", [
    (MIXED_EXTENT, 600.0, (1024, 768)),  # the moving viewers of bench_server
    (None, 3000.0, (1920, 1080)),  # bench_tiles' unbounded flight
])
def test_walks_select_as_before(step, extent, far, viewport):
    assert_same_chain(walk(120, step, viewport=viewport, far=far), 50.0, extent, LodConfig())


@pytest.mark.parametrize("config", [
    LodConfig(frustum_cull=False), LodConfig(hysteresis=0.0), LodConfig(sse_threshold=0.5),
    LodConfig(middle_distance=60.0, far_distance=300.0, horizon_distance=900.0, hysteresis=0.3),
], ids=["no-cull", "no-hysteresis", "fine", "short-rings"])
def test_other_settings_select_as_before(config):
    assert_same_chain(walk(60, 3.0), 50.0, None, config)
    assert_same_chain(walk(60, 3.0, viewport=(800, 600), far=1500.0), 20.0, (-400.0, -300.0, 500.0, 800.0), config)


def test_jumps_and_turns_select_as_before():
    # teleports, about-turns and a far plane that changes: the guess from the previous frame
    # is wrong at every level, then right again
    cams = []
    for i in range(40):
        x = (i % 5) * 3000.0 * (-1) ** i
        cams.append(CameraView((x, 5.0 + 30 * (i % 3), 17.0 * i), ((-1) ** i, -0.1, 0.3 * (i % 4)),
                               viewport=(1024, 768), far=(300.0, 600.0, 3000.0)[i % 3]))
    assert_same_chain(cams, 50.0, None, LodConfig())
    assert_same_chain(cams, 50.0, (-5000.0, -100.0, 5000.0, 800.0), LodConfig())


@settings(max_examples=80, deadline=None)
@given(x=st.floats(-1e5, 1e5), y=st.floats(-50, 800), z=st.floats(-1e5, 1e5),
       d=st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 0.1),
       fov=st.floats(5, 150), h=st.integers(64, 2048), far=st.floats(20, 4000),
       ts=st.sampled_from([20.0, 50.0, 128.0]), bounded=st.booleans(), move=st.floats(0, 200),
       turn=st.floats(-0.5, 0.5))
def test_random_cameras_select_as_before(x, y, z, d, fov, h, far, ts, bounded, move, turn):
    extent = (x - 700.0, z - 300.0, x + 1500.0, z + 900.0) if bounded else None
    turned = (d[0] + turn, d[1], d[2] - turn)
    assume(np.linalg.norm(turned) > 0.1)
    first = CameraView((x, y, z), d, fov_y=fov, viewport=(4 * h // 3, h), far=far)
    then = CameraView((x + move, y, z - move / 2), turned, fov_y=fov, viewport=(4 * h // 3, h), far=far)
    assert_same_chain([first, then, first], ts, extent, LodConfig())


def test_a_walk_that_holds_its_quadtree_takes_one_pass(monkeypatch):
    passes = []
    visit = tiles._visit
    monkeypatch.setattr(tiles, "_visit", lambda *a: passes.append(len(a[0])) or visit(*a))
    cams = list(walk(3, 0.3, x0=20.0))
    sel = select_tiles(cams[0], 50.0, MIXED_EXTENT)
    fresh = len(passes)  # without a previous selection: one pass per level
    assert fresh == math.ceil(math.log2(2 * 600.0 / 50.0)) + 1
    passes.clear()
    for c in cams[1:]:
        sel = select_tiles(c, 50.0, MIXED_EXTENT, previous=sel)
    assert len(passes) == 2  # 0.3 m on: the same tiles split, all levels measured at once each frame


def test_frustum_planes_as_before():
    rng = np.random.default_rng(7)
    dirs = [*rng.normal(size=(3000, 3)), (0, 1, 0), (0, -1, 0), (0, 1, 1e-12), (1e-11, -1, 0), (1, 0, 0),
            (0, 0, -1), (-0.0, 0.5, 0.0), (3, 0, 4)]
    for d in dirs:
        c = CameraView((1.0, 2.0, 3.0), d, fov_y=float(rng.uniform(5, 170)),
                       viewport=(int(rng.integers(1, 4000)), int(rng.integers(1, 4000))), far=100.0)
        new, old = c.frustum_planes(), reference_frustum_planes(c)
        assert new.shape == (4, 3) and new.dtype == np.float64
        assert np.array_equal(new, old) and np.array_equal(np.signbit(new), np.signbit(old)), d
