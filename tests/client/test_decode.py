"""Tiles decoded off the render thread: every kind, superseded copies, bad payloads."""
import threading
import time

import numpy as np
import pytest

from client.decode import TileDecoder
from server.bake.cloud_baker import build_cloud
from shared.cloud.params import HORIZON_CODECS
from shared.plant.generator import generate
from shared.render.canopy import card_fill, far_tile_canopy
from shared.wire.instances import encode_instances
from shared.wire.messages import TileRef
from shared.world.far_tile import encode_far_plants, merge_far_tile
from shared.world.placement import plants_in_tile
from shared.world.spec import load_world


@pytest.fixture(scope="module")
def world():
    return load_world("mixed-300")


@pytest.fixture(scope="module")
def coarse(gl_ctx, world):
    one = build_cloud(generate("fern", detail=0.3), ctx=gl_ctx, n_billboards=2, atlas_size=64)
    return [one] * len(world.species)


def wait_for(decoder, n, timeout=30.0):
    got, deadline = [], time.time() + timeout
    while len(got) < n and time.time() < deadline:
        got += decoder.take()
        time.sleep(0.01)
    return got


def test_every_kind_decodes_on_worker_threads(world, coarse):
    p = plants_in_tile(world, 0, 0)
    far = encode_far_plants((0.0, 0.0, 50.0, 50.0), p.positions, p.rotation, p.scale, p.species,
                            [c.id for c in coarse])
    horizon = coarse[0].to_bytes(HORIZON_CODECS)
    dec = TileDecoder(workers=2)
    seen = set()
    real = dec._timed

    def spy(*args):
        seen.add(threading.current_thread().name)
        return real(*args)

    dec._timed = spy
    dec.configure(world, np.full(len(world.species), 10.0), coarse)
    dec.submit(TileRef(0, 0, 0, "instances"), 1, encode_instances(world, 0, 0, p))
    dec.submit(TileRef(0, 0, 0, "far"), 2, far)
    dec.submit(TileRef(2, 0, 0, "horizon"), 3, horizon)
    got = {d.ref.kind: d for d in wait_for(dec, 3)}
    dec.close()
    assert set(got) == {"instances", "far", "horizon"} and not dec.errors
    assert all(name.startswith("cloudforest-decode") for name in seen)
    assert len(got["instances"].payload["pos"]) == len(p)
    want = merge_far_tile(coarse, p.positions, p.rotation, p.scale, p.species)
    assert len(got["far"].payload.vertices) == len(want.vertices)
    assert np.abs(got["far"].payload.positions() - want.positions()).max() < 0.01
    assert got["horizon"].payload.color[..., 3].tobytes() == coarse[0].color[..., 3].tobytes()
    # the ground's canopy grid is computed here, off the render thread, as the renderer would
    grid = far_tile_canopy(got["far"].payload, [card_fill(c) for c in coarse])
    assert np.array_equal(got["far"].canopy[0], grid[0]) and got["far"].canopy[0].max() > 0
    assert got["horizon"].canopy is not None and got["instances"].canopy is None
    assert dec.bytes_by_kind["far"] == len(far) and dec.tiles_by_kind == {"instances": 1, "far": 1, "horizon": 1}


def test_a_newer_copy_wins_and_bad_payloads_are_reported(world, coarse):
    dec = TileDecoder(workers=1)
    dec.configure(world, np.full(len(world.species), 10.0), coarse)
    ref = TileRef(0, 0, 0, "instances")
    p = plants_in_tile(world, 0, 0)
    dec.submit(ref, 1, encode_instances(world, 0, 0, p))
    dec.submit(ref, 2, encode_instances(world, 0, 0, p))
    dec.submit(TileRef(0, 1, 0, "far"), 2, b"not a tile")
    time.sleep(0.5)
    got = wait_for(dec, 1)
    time.sleep(0.2)
    got += dec.take()
    dec.close()
    assert [d.lod for d in got if d.ref == ref] == [2]  # the first copy was superseded
    assert len(dec.errors) == 1 and dec.errors[0][0] == TileRef(0, 1, 0, "far") and "far-tile" in dec.errors[0][1]
    assert dec.pending == set()


def test_configure_comes_first(world):
    dec = TileDecoder()
    with pytest.raises(RuntimeError, match="configure"):
        dec.submit(TileRef(0, 0, 0, "far"), 2, b"")
    dec.close()


def test_tiles_are_merged_for_canopy_surfaces_only_when_the_client_bakes_them(world, coarse):
    p = plants_in_tile(world, 0, 0)
    far = encode_far_plants((0.0, 0.0, 50.0, 50.0), p.positions, p.rotation, p.scale, p.species,
                            [c.id for c in coarse])
    heights = np.full(len(world.species), 10.0)  # every species tall enough for a surface
    got = {}
    for surfaces in (False, True):
        dec = TileDecoder(workers=1)
        dec.configure(world, heights, coarse, coarse if surfaces else None)
        dec.submit(TileRef(0, 0, 0, "instances"), 1, encode_instances(world, 0, 0, p))
        dec.submit(TileRef(0, 0, 0, "far"), 2, far)
        got[surfaces] = {d.ref.kind: d for d in wait_for(dec, 2)}
        dec.close()
        assert not dec.errors
    assert got[False]["instances"].surface is None and got[False]["far"].surface is None, "no surfaces: no merge"
    assert got[True]["instances"].surface is not None and got[True]["far"].surface is not None
    assert len(got[True]["instances"].surface.vertices) > 0
    for kind in ("instances", "far"):
        assert got[False][kind].nbytes < got[True][kind].nbytes, f"{kind}: the merge no longer counts"
