"""A merged far tile: one draw call, and it looks like drawing each plant's cloud."""
import numpy as np

from shared.cloud.cards import cloud_cards
import pytest

from server.bake.cloud_baker import build_cloud
from shared.render.camera import Camera
from shared.world.far_tile import (VERTEX_DTYPE, FarTile, decode_far_plants, decode_far_tile, encode_far_plants,
                                   merge_far_tile, yaw_matrices)
from shared.plant.generator import generate
from shared.render.lighting import Light, sun_direction
from shared.render.passes.billboards import BillboardPass
from shared.render.passes.far_tiles import FarTilePass
from shared.gl.target import OffscreenTarget


@pytest.fixture(scope="module")
def coarse_clouds(gl_ctx):
    return [build_cloud(generate(name, detail=0.3), ctx=gl_ctx, n_billboards=6, atlas_size=256)
            for name in ("oak", "spruce")]


def plants(n=40, seed=0):
    rng = np.random.default_rng(seed)
    pos = np.column_stack([rng.uniform(0, 50, n), np.zeros(n), rng.uniform(0, 50, n)])
    return pos, rng.uniform(0, 2 * np.pi, n), rng.uniform(0.7, 1.2, n), rng.integers(0, 2, n)


def test_merge_layout_and_round_trip(coarse_clouds):
    pos, rot, scale, sp = plants()
    tile = merge_far_tile(coarse_clouds, pos, rot, scale, sp)
    cards = [cloud_cards(c) for c in coarse_clouds]  # each billboard is its tight card
    assert len(tile.vertices) == sum(len(cards[s].positions) for s in sp)
    assert len(tile.indices) == 3 * sum(len(cards[s].triangles) for s in sp)
    assert VERTEX_DTYPE.itemsize == 16
    # dequantised card vertices match the float transform within the quantisation step
    first = np.flatnonzero(sp == 0)[0]  # slot 0's plants come first, in order
    want = (yaw_matrices(rot[first:first + 1])[0] @ cards[0].positions.T).T * scale[first] + pos[first]
    step = (tile.bounds[1] - tile.bounds[0]) / 65535
    assert np.all(np.abs(tile.positions()[: len(want)] - want) <= step + 1e-4)
    back = FarTile.from_bytes(tile.to_bytes())
    assert back.vertices.tobytes() == tile.vertices.tobytes() and back.layers == tile.layers
    with pytest.raises(ValueError, match="far-tile"):
        FarTile.from_bytes(b"garbage")
    with pytest.raises(ValueError, match="species slots"):
        merge_far_tile(coarse_clouds, pos, rot, scale, sp + 5)


@pytest.mark.parametrize("sun", [None, (300.0, 12.0)], ids=["default sun", "low sun"])
def test_merged_tile_is_one_draw_and_matches_per_plant(gl_ctx, coarse_clouds, sun):
    # a low sun from the side: the baked visibility must turn with each plant's yaw alike in both
    pos, rot, scale, sp = plants()
    tile = merge_far_tile(coarse_clouds, pos, rot, scale, sp)
    cam = Camera(position=(25, 40, -60), target=(25, 5, 25), fov=45, near=1, far=500)
    light = Light(sun_dir=None if sun is None else sun_direction(*sun))
    size = (256, 192)
    with OffscreenTarget(gl_ctx, size) as t:
        fp = FarTilePass(gl_ctx, coarse_clouds)
        gpu = fp.upload(tile)
        t.use()
        fp.begin(cam, light, size[0] / size[1])
        calls = fp.draw(gpu)
        merged = t.read()
        fp.release_all()
        bp = BillboardPass(gl_ctx)
        gpus = [bp.upload(c) for c in coarse_clouds]
        t.use()
        per_plant_calls = 0
        for p, r, s, k in zip(pos, rot, scale, sp):
            m = np.eye(4)
            m[:3, :3] = yaw_matrices(np.array([r]))[0] * s
            m[:3, 3] = p
            per_plant_calls += bp.draw(gpus[k], cam, light, size[0] / size[1], model_matrix=m)
        single = t.read()
        bp.release_all()
    assert calls == 1 and per_plant_calls == len(pos)
    a, b = merged[..., 3] > 127, single[..., 3] > 127
    assert a.mean() > 0.05, "far tile drew (almost) nothing"
    iou = (a & b).sum() / (a | b).sum()
    diff = np.abs(merged[..., :3].astype(float) - single[..., :3].astype(float))[a & b].mean()
    print(f"far tile vs per-plant: IoU {iou:.3f}, mean colour difference {diff:.1f}/255")
    # (with the low sun, a gradient left unturned doubles the difference: 6.5 measured)
    assert iou > 0.85 and diff < (12 if sun is None else 4)


def test_horizon_slices_look_like_the_far_tile(gl_ctx, coarse_clouds):
    from server.bake.horizon import bake_horizon_tile
    pos, rot, scale, sp = plants(120, seed=3)
    tile = merge_far_tile(coarse_clouds, pos, rot, scale, sp)
    fp = FarTilePass(gl_ctx, coarse_clouds)
    horizon = bake_horizon_tile(gl_ctx, fp, tile, level=2, k=3, texels=256)
    assert horizon.n_billboards == 6 and horizon.meta["kind"] == "horizon"
    # the plants' visibility travels into the slices, alpha as the colour's
    assert horizon.has_visibility and np.array_equal(horizon.visibility[..., 3], horizon.color[..., 3])
    assert horizon.visibility[horizon.color[..., 3] > 0, 0].std() > 5
    cam = Camera(position=(25, 60, -250), target=(25, 5, 25), fov=30, near=10, far=1000)
    light = Light()
    size = (192, 128)
    with OffscreenTarget(gl_ctx, size) as t:
        t.use()
        fp.begin(cam, light, size[0] / size[1])
        fp.draw(fp.upload(tile))
        far = t.read()
        bp = BillboardPass(gl_ctx)
        t.use()
        bp.draw(bp.upload(horizon), cam, light, size[0] / size[1])
        hor = t.read()
        bp.release_all()
    fp.release_all()
    a, b = far[..., 3] > 127, hor[..., 3] > 127
    iou = (a & b).sum() / (a | b).sum()
    print(f"horizon vs far tile: IoU {iou:.3f}, coverage {a.mean():.3f} / {b.mean():.3f}")
    assert a.mean() > 0.02 and iou > 0.6


def test_plant_list_merges_to_the_server_side_tile(coarse_clouds):
    """The wire's plant list, merged by the receiver, is the merged tile within quantisation."""
    pos, rot, scale, sp = plants(n=60, seed=3)
    pos[:, 1] = np.linspace(2.0, 9.0, len(pos))  # some relief, so y is quantised too
    layers = [c.id for c in coarse_clouds]
    data = encode_far_plants((0.0, 0.0, 50.0, 50.0), pos, rot, scale, sp, layers, meta={"tile": [0, 0, 0]})
    assert len(data) * 10 < len(merge_far_tile(coarse_clouds, pos, rot, scale, sp).to_bytes())
    header, p2, r2, s2, sp2 = decode_far_plants(data)
    assert header["n_plants"] == 60 and header["meta"] == {"tile": [0, 0, 0]}
    np.testing.assert_array_equal(sp2, sp)
    assert np.abs(p2 - pos).max() <= 50.0 / 65535 and np.abs(s2 - scale).max() <= 0.5 / 65535 + 1e-9
    assert np.abs(np.angle(np.exp(1j * (r2 - rot)))).max() <= np.pi / 65536 + 1e-9
    tile = decode_far_tile(data, coarse_clouds)
    want = merge_far_tile(coarse_clouds, p2, r2, s2, sp2)
    assert tile.vertices.tobytes() == want.vertices.tobytes() and tile.layers == layers
    ref = merge_far_tile(coarse_clouds, pos, rot, scale, sp)
    assert np.abs(tile.positions() - ref.positions()).max() < 0.01  # metres
    # the merged payload still decodes through the same entry point
    assert decode_far_tile(ref.to_bytes(), coarse_clouds).vertices.tobytes() == ref.vertices.tobytes()


def test_plant_list_rejects_bad_input(coarse_clouds):
    pos, rot, scale, sp = plants(n=10)
    layers = [c.id for c in coarse_clouds]
    with pytest.raises(ValueError, match="outside the tile"):
        encode_far_plants((0.0, 0.0, 10.0, 10.0), pos, rot, scale, sp, layers)
    with pytest.raises(ValueError, match="species slots"):
        encode_far_plants((0.0, 0.0, 50.0, 50.0), pos, rot, scale, sp + 2, layers)
    with pytest.raises(ValueError, match="bounds_xz"):
        encode_far_plants((0.0, 0.0, 0.0, 50.0), pos, rot, scale, sp, layers)
    data = encode_far_plants((0.0, 0.0, 50.0, 50.0), pos, rot, scale, sp, layers)
    with pytest.raises(ValueError, match="other coarse clouds"):
        decode_far_tile(data, coarse_clouds[::-1])
    for bad in (b"garbage", data[: len(data) // 2]):
        with pytest.raises(ValueError, match="far-tile"):
            decode_far_tile(bad, coarse_clouds)
