"""The websocket wire protocol (msgpack binary frames), version 1.

Both sides import this module: the server validates every client frame with
:func:`parse_client`, the client builds its frames with the ``make_*``
helpers. See docs/protocol.md for the prose version.
"""
from __future__ import annotations

import math

import msgpack

from shared.wire.messages import MAX_COORD, TILE_KINDS, CameraView, TileRef

PROTOCOL_VERSION = 1
MAX_CLIENT_FRAME = 64 * 1024        # bytes; larger frames close the socket (1009)
MAX_TILES_PER_MESSAGE = 4096
MAX_HAVE = 65536                    # tiles the server tracks as held per connection; more: error have_full
MAX_BAKE_LEVEL = 4                  # far and horizon tiles above this level are never baked (4x cost per level)
MAX_TILE_INDEX = 2**24              # |x|, |z| of a tile named over REST stay below this

# Close codes (RFC 6455 and the private range).
CLOSE_PROTOCOL_ERROR = 1002
CLOSE_UNSUPPORTED = 1003
CLOSE_POLICY = 1008                 # the handshake's Origin is not allowed
CLOSE_TOO_BIG = 1009
CLOSE_INTERNAL = 1011               # the server failed (a bug); reconnecting is fine
CLOSE_TRY_LATER = 1013              # the server has its maximum of connections
CLOSE_BAD_HELLO = 4000
CLOSE_UNKNOWN_WORLD = 4004
CLOSE_IDLE = 4008                   # no frame from the client within the idle timeout

CLIENT_TYPES = ("hello", "camera", "have", "release", "ping")


class ProtocolError(ValueError):
    """A malformed client frame. ``code`` is short and stable, for error frames."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code


def pack(msg: dict) -> bytes:
    return msgpack.packb(msg, use_bin_type=True)


# A tile frame's entries in the order every tile frame has them: the per-send head
# (the client's camera ``seq`` and the tile's place in its view), then the shared body.
TILE_HEAD = ("type", "seq", "key", "kind", "lod", "distance")
TILE_BODY = ("asset", "data")
_TILE_MAP = bytes([0x80 | (len(TILE_HEAD) + len(TILE_BODY))])  # a msgpack fixmap header


def tile_body(asset: str | None, data: bytes) -> bytes:
    """The ``asset`` and ``data`` entries of a tile frame, msgpack-encoded once per payload, so
    every send of it to every client shares these bytes (see :func:`make_tile`)."""
    return b"".join((msgpack.packb("asset"), msgpack.packb(asset), msgpack.packb("data"),
                     msgpack.packb(data, use_bin_type=True)))


def body_payload(body: bytes, size: int) -> bytes:
    """The ``data`` payload (``size`` bytes, the body's tail) of a :func:`tile_body`."""
    return body[len(body) - size:]


def make_tile(seq: int, key, kind: str, lod: int, distance: float, body: bytes) -> bytes:
    """A ``tile`` frame: the map of :data:`TILE_HEAD` then :data:`TILE_BODY` entries, byte for byte
    what packing the whole dict gives; only the small head is encoded per send."""
    values = ("tile", int(seq), [int(v) for v in key], kind, int(lod), round(float(distance), 2))
    return b"".join((_TILE_MAP, *(msgpack.packb(x) for kv in zip(TILE_HEAD, values) for x in kv), body))


def unpack(data: bytes) -> dict:
    return msgpack.unpackb(data, raw=False, strict_map_key=True)


def _number(msg: dict, key: str, lo: float, hi: float) -> float:
    v = msg.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ProtocolError("bad_field", f"{key!r} must be a number, got {type(v).__name__}")
    v = float(v)
    if not math.isfinite(v) or not lo <= v <= hi:
        raise ProtocolError("bad_value", f"{key!r} = {v!r} must be finite and within [{lo}, {hi}]")
    return v


def _vec(msg: dict, key: str, n: int, bound: float) -> list[float]:
    v = msg.get(key)
    if not isinstance(v, (list, tuple)) or len(v) != n:
        raise ProtocolError("bad_field", f"{key!r} must be a list of {n} numbers")
    out = []
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(float(x)) or abs(x) > bound:
            raise ProtocolError("bad_value", f"{key}[{i}] = {x!r} must be a finite number within +-{bound:g}")
        out.append(float(x))
    return out


def _tiles(msg: dict) -> list[TileRef]:
    """Tile entries [level, x, z, kind], or [level, x, z] for every kind of that tile."""
    v = msg.get("tiles")
    if not isinstance(v, (list, tuple)) or len(v) > MAX_TILES_PER_MESSAGE:
        raise ProtocolError("bad_field", f"'tiles' must be a list of at most {MAX_TILES_PER_MESSAGE} "
                                         "[level, x, z, kind]")
    out = []
    for t in v:
        if (not isinstance(t, (list, tuple)) or len(t) not in (3, 4)
                or not all(isinstance(c, int) and not isinstance(c, bool) for c in t[:3])):
            raise ProtocolError("bad_field", f"tile {t!r} must be [level, x, z, kind] (integers and a kind)")
        level, x, z = t[:3]
        if not 0 <= level <= 20 or abs(x) > 2**31 or abs(z) > 2**31:
            raise ProtocolError("bad_value", f"tile {t!r} is out of range")
        if len(t) == 4 and t[3] not in TILE_KINDS:
            raise ProtocolError("bad_value", f"tile {t!r}: kind must be one of {TILE_KINDS}")
        out.extend(TileRef(level, x, z, k) for k in ((t[3],) if len(t) == 4 else TILE_KINDS))
    return out


def parse_client(data) -> dict:
    """Validate one client frame; returns a normalised dict or raises ProtocolError."""
    if not isinstance(data, (bytes, bytearray)):
        raise ProtocolError("not_binary", "frames must be binary msgpack")
    if len(data) > MAX_CLIENT_FRAME:
        raise ProtocolError("too_big", f"frame of {len(data)} bytes exceeds {MAX_CLIENT_FRAME}")
    try:
        msg = unpack(bytes(data))
    except Exception as err:
        raise ProtocolError("bad_msgpack", f"frame is not valid msgpack: {type(err).__name__}") from None
    if not isinstance(msg, dict):
        raise ProtocolError("not_a_map", "a frame must be a msgpack map")
    kind = msg.get("type")
    if kind not in CLIENT_TYPES:
        raise ProtocolError("unknown_type", f"unknown message type {kind!r}; expected one of {CLIENT_TYPES}")
    if kind == "hello":
        version = msg.get("version")
        if version != PROTOCOL_VERSION:
            raise ProtocolError("bad_version", f"protocol version {version!r} is not supported (server speaks {PROTOCOL_VERSION})")
        world = msg.get("world")
        if world is not None and (not isinstance(world, str) or not 0 < len(world) <= 128):
            raise ProtocolError("bad_field", "'world' must be a world id or name")
        have = _tiles({"tiles": msg.get("have", [])})
        return {"type": "hello", "version": version, "world": world, "have": have}
    if kind == "camera":
        seq = msg.get("seq", 0)
        if not isinstance(seq, int) or isinstance(seq, bool) or not 0 <= seq < 2**53:
            raise ProtocolError("bad_field", "'seq' must be a non-negative integer")
        d = _vec(msg, "direction", 3, 1e3)
        norm = math.sqrt(sum(x * x for x in d))
        if norm < 1e-6:
            raise ProtocolError("bad_value", "'direction' must not be zero")
        vp = _vec(msg, "viewport", 2, 16384)
        if min(vp) < 1:
            raise ProtocolError("bad_value", "'viewport' must be at least 1x1")
        fov = _number(msg, "fov", 1.0, 179.0)
        position = _vec(msg, "position", 3, MAX_COORD)
        far = _number(msg, "far", 1.0, 1e6)
        try:
            view = CameraView(position, d, fov_y=fov, viewport=(int(vp[0]), int(vp[1])), far=far)
        except ValueError as err:
            raise ProtocolError("bad_camera", str(err)) from None
        return {"type": "camera", "seq": seq, "camera": view}
    if kind in ("have", "release"):
        return {"type": kind, "tiles": _tiles(msg)}
    return {"type": "ping"}


def make_hello(world: str | None, have=()) -> bytes:
    """``have``: the :class:`TileRef` s the client still holds (sent again after a reconnect)."""
    return pack({"type": "hello", "version": PROTOCOL_VERSION, "world": world,
                 "have": [TileRef(*t).to_wire() for t in have]})


def make_camera(seq: int, camera: CameraView) -> bytes:
    return pack({"type": "camera", "seq": int(seq), **camera.to_wire()})


def make_tiles(kind: str, tiles) -> bytes:
    """A ``have`` or ``release`` frame listing :class:`TileRef` s."""
    return pack({"type": kind, "tiles": [TileRef(*t).to_wire() for t in tiles]})


def make_error(code: str, message: str) -> bytes:
    return pack({"type": "error", "code": code, "message": message})
