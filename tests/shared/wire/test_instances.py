"""Instance wire codec: round trip within the documented errors, malformed data."""
import numpy as np
import pytest

from shared.wire.instances import BYTES_PER_PLANT, HEADER_SIZE, decode_instances, encode_instances
from shared.world.placement import plants_in_tile
from shared.world.spec import BUILTIN_WORLDS

MIXED = BUILTIN_WORLDS["mixed-300"]
FOREST = BUILTIN_WORLDS["forest-1000"]
SMALL = BUILTIN_WORLDS["small-forest-300"]


@pytest.mark.parametrize("world, tile", [(MIXED, (0, 0)), (FOREST, (-4, 3)), (SMALL, (2, -3))])
def test_encode_decode_round_trip(world, tile):
    p = plants_in_tile(world, *tile)
    data = encode_instances(world, *tile, p)
    assert len(data) == HEADER_SIZE + BYTES_PER_PLANT * len(p) and BYTES_PER_PLANT <= 8
    assert HEADER_SIZE <= 16
    q = decode_instances(world, *tile, data)
    assert len(q) == len(p)
    np.testing.assert_array_equal(q.species, p.species)
    ts = world.tile_size
    dx = np.abs(q.positions[:, [0, 2]].astype(np.float64) - p.positions[:, [0, 2]])
    assert dx.max() <= ts / 131070 + 1e-5
    assert np.abs(q.positions[:, 1].astype(np.float64) - p.positions[:, 1]).max() <= 0.005 + 1e-5
    dr = np.abs((q.rotation.astype(np.float64) - p.rotation + np.pi) % (2 * np.pi) - np.pi)
    assert dr.max() <= np.pi / 64 + 1e-6
    span = np.array([r.scale[1] - r.scale[0] for r in world.species])[p.species]
    assert np.all(np.abs(q.scale.astype(np.float64) - p.scale) <= span / 126 + 1e-6)
    assert encode_instances(world, *tile, q) == encode_instances(world, *tile, decode_instances(world, *tile, data))


def test_encode_empty_tile():
    data = encode_instances(MIXED, 10, 10, plants_in_tile(MIXED, 10, 10))
    assert len(data) == HEADER_SIZE
    assert len(decode_instances(MIXED, 10, 10, data)) == 0


def test_decode_rejects_malformed():
    p = plants_in_tile(FOREST, 0, 0)
    data = encode_instances(FOREST, 0, 0, p)
    bad = [
        data[:-1],                      # truncated
        data + b"\0",                   # trailing byte
        data[:10],                      # shorter than the header
        b"XXXX" + data[4:],             # magic
        data[:4] + (len(p) + 1).to_bytes(4, "little") + data[8:],  # count
    ]
    for d in bad:
        with pytest.raises(ValueError):
            decode_instances(FOREST, 0, 0, d)
    with pytest.raises(ValueError, match="tile"):
        decode_instances(FOREST, 1, 0, data)          # another tile's data
    with pytest.raises(ValueError, match="tile"):
        decode_instances(MIXED, 0, 0, data)           # another world's data
    corrupt = bytearray(data)
    corrupt[HEADER_SIZE + 6] |= 0x0F                   # species bits -> 15
    with pytest.raises(ValueError, match="species"):
        decode_instances(FOREST, 0, 0, bytes(corrupt))
    with pytest.raises(ValueError):
        decode_instances(FOREST, 0, 0, "text")
    with pytest.raises(ValueError, match="outside"):
        encode_instances(FOREST, 1, 0, p)             # plants of another tile


@pytest.mark.parametrize("world, tile", [(MIXED, (0, 0)), (FOREST, (-4, 3))])
def test_deflated_records_decode_to_the_same_plants(world, tile):
    p = plants_in_tile(world, *tile)
    plain, packed = encode_instances(world, *tile, p), encode_instances(world, *tile, p, deflate=True)
    assert packed[:4] == b"CFI2" and len(packed) * 1.1 < len(plain)
    a, b = decode_instances(world, *tile, plain), decode_instances(world, *tile, packed)
    for f in ("positions", "rotation", "scale", "species"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))


def test_deflated_records_reject_malformed():
    p = plants_in_tile(MIXED, 0, 0)
    data = encode_instances(MIXED, 0, 0, p, deflate=True)
    import zlib
    bomb = data[:HEADER_SIZE] + zlib.compress(bytes(BYTES_PER_PLANT * len(p) * 50))
    huge = data[:4] + (1 << 30).to_bytes(4, "little") + data[8:]
    with pytest.raises(ValueError, match="more than"):
        decode_instances(MIXED, 0, 0, huge)
    for bad, match in ((data[:-5], "inflate"), (data[:HEADER_SIZE] + b"junkjunk", "inflate"), (bomb, "inflate"),
                       (data[:4] + (len(p) + 1).to_bytes(4, "little") + data[8:], "inflate")):
        with pytest.raises(ValueError, match=match):
            decode_instances(MIXED, 0, 0, bad)
