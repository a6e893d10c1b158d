"""Instance wire codec: a tile's plants as 16 bytes of header + 8 bytes per plant.

:class:`TilePlants` holds the plants of one tile (what placement computes and
the client draws); :func:`encode_instances` packs them tile-relative into the
format documented there, :func:`decode_instances` unpacks them.

The codec reads only three things of the world, by duck typing (it sits
below :mod:`shared.world` and does not import it): ``world.id`` (a string),
``world.tile_size`` (metres) and ``world.species[i].scale`` ((min, max) of
rule i); a :class:`shared.world.spec.WorldSpec` has them.
"""
from __future__ import annotations

import numbers
import struct
import zlib
from dataclasses import dataclass

import numpy as np

__all__ = [
    "TilePlants",
    "encode_instances",
    "decode_instances",
    "check_tile_index",
    "MAX_ABS_COORD",
    "HEADER_SIZE",
    "BYTES_PER_PLANT",
]

# World coordinates lie within +-MAX_ABS_COORD metres: placement works in
# float64 metres and hashes int64 cell indices, and 1e9 m keeps both exact to
# well below a millimetre. Tiles beyond raise ValueError. Defined here, the
# lowest stage that checks it; shared.world.spec re-exports it.
MAX_ABS_COORD = 1e9

HEADER = struct.Struct("<4sIiI")        # magic, count, base height (cm), tile key
HEADER_SIZE = HEADER.size               # 16
BYTES_PER_PLANT = 8
_MAGIC = b"CFI1"
# The same records byte-plane shuffled (every record's first byte, then every second byte, ...)
# and deflated: positions are random but their high bytes, heights and packed fields are not,
# so a tile shrinks by about 1.35x (mixed-300: 124 KB -> 90 KB).
_MAGIC_DEFLATED = b"CFI2"
# No tile holds more (a dense mixed-300 tile holds about 15,000); bounds what a small deflated
# frame may claim to inflate to.
MAX_PLANTS = 1 << 21


@dataclass(frozen=True, eq=False)
class TilePlants:
    """Plant instances of one tile (N plants).

    positions (N, 3) float32  world x, y (terrain height), z in metres
    rotation  (N,)   float32  radians about +Y, in [0, 2 pi)
    scale     (N,)   float32  size multiplier, within the rule's scale range
    species   (N,)   uint8    index into ``world.species``
    """

    positions: np.ndarray
    rotation: np.ndarray
    scale: np.ndarray
    species: np.ndarray

    def __len__(self) -> int:
        return int(self.species.shape[0])

    @staticmethod
    def empty() -> "TilePlants":
        return TilePlants(np.zeros((0, 3), np.float32), np.zeros(0, np.float32),
                          np.zeros(0, np.float32), np.zeros(0, np.uint8))


def check_tile_index(tile_size: float, tx, tz) -> tuple[int, int]:
    """(tx, tz) as ints; ValueError unless both are integers and the base tile
    (tx, tz) of side ``tile_size`` metres lies within +-MAX_ABS_COORD."""
    for name, v in (("tx", tx), ("tz", tz)):
        if isinstance(v, bool) or not isinstance(v, numbers.Integral):
            raise ValueError(f"{name} must be an integer, got {v!r}")
    lim = MAX_ABS_COORD / tile_size
    if max(abs(int(tx)), abs(int(tx) + 1), abs(int(tz)), abs(int(tz) + 1)) > lim:
        raise ValueError(f"tile ({tx}, {tz}) lies beyond +-{MAX_ABS_COORD:g} m "
                         f"(|tile index| + 1 <= {int(lim)} for tile_size {tile_size:g})")
    return int(tx), int(tz)


def _check_tile(world, tx, tz) -> tuple[int, int]:
    if not all(hasattr(world, a) for a in ("id", "tile_size", "species")):
        raise ValueError(f"world must be a WorldSpec, got {type(world).__name__}")
    return check_tile_index(world.tile_size, tx, tz)


def _tile_key(world, tx: int, tz: int) -> int:
    return zlib.crc32(f"{world.id}:{tx}:{tz}".encode("ascii"))


def encode_instances(world, tx: int, tz: int, plants: TilePlants, deflate: bool = False) -> bytes:
    """Compact bytes of a tile's plants: a 16-byte header + 8 bytes per plant
    (``deflate``: the header with magic ``b"CFI2"``, then the records byte-plane
    shuffled and zlib-compressed; :func:`decode_instances` reads both).

    Layout, little-endian:

    header  magic ``b"CFI1"`` | uint32 count N | int32 base height in cm
            (the lowest plant's y, rounded) | uint32 crc32 of
            ``f"{world.id}:{tx}:{tz}"`` (catches decoding against the wrong
            world or tile)
    plant   4 x uint16: x, y, z, packed, where
            x = round((x - tx*S) / S * 65535), S = tile_size, z likewise
            (error <= S / 131070, 0.38 mm for 50 m tiles);
            y = round(y * 100) - base, centimetres (error <= 5 mm; the
            tile's plants must span < 655.35 m of height);
            packed bits 0-3 species index, 4-9 rotation in steps of
            2 pi / 64 (error <= pi / 64 rad, wrapping), 10-15 scale in 63
            steps over the rule's (min, max) (error <= (max - min) / 126).
    """
    tx, tz = _check_tile(world, tx, tz)
    n = len(plants)
    sp = np.asarray(plants.species)
    pos = np.asarray(plants.positions, dtype=np.float64).reshape(n, 3)
    if sp.shape != (n,) or np.asarray(plants.rotation).shape != (n,) or np.asarray(plants.scale).shape != (n,):
        raise ValueError("plants: positions, rotation, scale and species must have matching lengths")
    if n and int(sp.max()) >= len(world.species):
        raise ValueError(f"plants.species holds index {int(sp.max())} but the world has "
                         f"{len(world.species)} rules")
    if not np.all(np.isfinite(pos)):
        raise ValueError("plants.positions must be finite")
    if n > MAX_PLANTS:
        raise ValueError(f"{n} plants in one tile: at most {MAX_PLANTS} are encoded")
    ts = world.tile_size
    qx = np.rint((pos[:, 0] - tx * ts) / ts * 65535.0)
    qz = np.rint((pos[:, 2] - tz * ts) / ts * 65535.0)
    # float32 positions of far tiles may round past the border by one ulp.
    far = (max(abs(tx), abs(tz)) + 1) * ts
    slack = 1.0 + float(np.spacing(np.float32(far))) / ts * 65535.0
    if n and (qx.min() < -slack or qx.max() > 65535 + slack or qz.min() < -slack or qz.max() > 65535 + slack):
        raise ValueError(f"plants lie outside tile ({tx}, {tz})")
    np.clip(qx, 0, 65535, out=qx)
    np.clip(qz, 0, 65535, out=qz)
    ycm = np.rint(pos[:, 1] * 100.0)
    base = int(ycm.min()) if n else 0
    qy = ycm - base
    if n and qy.max() > 65535:
        raise ValueError(f"plants of tile ({tx}, {tz}) span {qy.max() / 100:.2f} m of height (max 655.35)")
    lo = np.array([r.scale[0] for r in world.species])[sp.astype(np.intp)] if n else np.zeros(0)
    hi = np.array([r.scale[1] for r in world.species])[sp.astype(np.intp)] if n else np.zeros(0)
    span = np.where(hi > lo, hi - lo, 1.0)
    qs = np.clip(np.rint((np.asarray(plants.scale, np.float64) - lo) / span * 63.0), 0, 63)
    qr = np.rint(np.asarray(plants.rotation, np.float64) * (64.0 / (2 * np.pi))) % 64
    packed = sp.astype(np.uint16) | (qr.astype(np.uint16) << 4) | (qs.astype(np.uint16) << 10)
    rec = np.empty((n, 4), "<u2")
    rec[:, 0], rec[:, 1], rec[:, 2], rec[:, 3] = qx, qy, qz, packed
    if deflate:
        planes = rec.view(np.uint8).reshape(n, BYTES_PER_PLANT).T.tobytes()
        return HEADER.pack(_MAGIC_DEFLATED, n, base, _tile_key(world, tx, tz)) + zlib.compress(planes, 6)
    return HEADER.pack(_MAGIC, n, base, _tile_key(world, tx, tz)) + rec.tobytes()


def decode_instances(world, tx: int, tz: int, data: bytes) -> TilePlants:
    """Inverse of :func:`encode_instances`; ValueError for malformed data."""
    tx, tz = _check_tile(world, tx, tz)
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise ValueError(f"data must be bytes, got {type(data).__name__}")
    data = bytes(data)
    if len(data) < HEADER_SIZE:
        raise ValueError(f"instance data too short: {len(data)} bytes, header is {HEADER_SIZE}")
    magic, n, base, key = HEADER.unpack_from(data)
    if magic not in (_MAGIC, _MAGIC_DEFLATED):
        raise ValueError(f"bad instance header: magic {magic!r}, expected {_MAGIC!r} or {_MAGIC_DEFLATED!r}")
    if key != _tile_key(world, tx, tz):
        raise ValueError(f"bad instance header: data is not for tile ({tx}, {tz}) of world {world.id}")
    if n > MAX_PLANTS:
        raise ValueError(f"instance data claims {n} plants, more than the {MAX_PLANTS} a tile may hold")
    if magic == _MAGIC_DEFLATED:
        try:
            # never inflate past what the header's count needs (a small frame cannot blow up)
            z = zlib.decompressobj()
            planes = z.decompress(data[HEADER_SIZE:], BYTES_PER_PLANT * n + 1)
        except zlib.error as err:
            raise ValueError(f"instance data does not inflate: {err}") from None
        if len(planes) != BYTES_PER_PLANT * n or z.unconsumed_tail or not z.eof:
            raise ValueError(f"instance data inflates to {len(planes)} bytes, header count {n} needs "
                             f"{BYTES_PER_PLANT * n}")
        data = data[:HEADER_SIZE] + np.frombuffer(planes, np.uint8).reshape(BYTES_PER_PLANT, n).T.tobytes()
    if len(data) != HEADER_SIZE + BYTES_PER_PLANT * n:
        raise ValueError(f"instance data length {len(data)} does not match header count {n} "
                         f"(expected {HEADER_SIZE + BYTES_PER_PLANT * n})")
    rec = np.frombuffer(data, "<u2", offset=HEADER_SIZE).reshape(n, 4).astype(np.int64)
    packed = rec[:, 3]
    sp = packed & 15
    if n and int(sp.max()) >= len(world.species):
        raise ValueError(f"instance data holds species index {int(sp.max())}, world has {len(world.species)}")
    ts = world.tile_size
    pos = np.empty((n, 3), np.float64)
    pos[:, 0] = tx * ts + rec[:, 0] * (ts / 65535.0)
    pos[:, 1] = (rec[:, 1] + base) / 100.0
    pos[:, 2] = tz * ts + rec[:, 2] * (ts / 65535.0)
    rot = ((packed >> 4) & 63) * (2 * np.pi / 64.0)
    lo = np.array([r.scale[0] for r in world.species] or [0.0])[sp]
    hi = np.array([r.scale[1] for r in world.species] or [0.0])[sp]
    sc = lo + ((packed >> 10) & 63) / 63.0 * (hi - lo)
    return TilePlants(pos.astype(np.float32), rot.astype(np.float32), sc.astype(np.float32), sp.astype(np.uint8))
