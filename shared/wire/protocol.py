"""The websocket wire protocol (msgpack binary frames), version 1.

Both sides import this module: the server validates every client frame with
:func:`parse_client`, the client builds its frames with the ``make_*``
helpers. See docs/protocol.md for the prose version.
"""
from __future__ import annotations

import math

import msgpack

PROTOCOL_VERSION = 1
MAX_CLIENT_FRAME = 64 * 1024        # bytes; larger frames close the socket (1009)
MAX_COORD = 1e7                     # metres; beyond this a coordinate is absurd
MAX_TILES_PER_MESSAGE = 4096

# Close codes (RFC 6455 and the private range).
CLOSE_PROTOCOL_ERROR = 1002
CLOSE_UNSUPPORTED = 1003
CLOSE_TOO_BIG = 1009
CLOSE_BAD_HELLO = 4000
CLOSE_UNKNOWN_WORLD = 4004

CLIENT_TYPES = ("hello", "camera", "have", "release", "ping")
SERVER_TYPES = ("welcome", "tileset", "tile", "error", "pong")


class ProtocolError(ValueError):
    """A malformed client frame. ``code`` is short and stable, for error frames."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code


def pack(msg: dict) -> bytes:
    return msgpack.packb(msg, use_bin_type=True)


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


def _tiles(msg: dict) -> list[tuple[int, int, int]]:
    v = msg.get("tiles")
    if not isinstance(v, (list, tuple)) or len(v) > MAX_TILES_PER_MESSAGE:
        raise ProtocolError("bad_field", f"'tiles' must be a list of at most {MAX_TILES_PER_MESSAGE} [level, x, z]")
    out = []
    for t in v:
        if (not isinstance(t, (list, tuple)) or len(t) != 3
                or not all(isinstance(c, int) and not isinstance(c, bool) for c in t)):
            raise ProtocolError("bad_field", f"tile {t!r} must be [level, x, z] integers")
        level, x, z = t
        if not 0 <= level <= 20 or abs(x) > 2**31 or abs(z) > 2**31:
            raise ProtocolError("bad_value", f"tile {t!r} is out of range")
        out.append((level, x, z))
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
        return {"type": "camera", "seq": seq, "position": _vec(msg, "position", 3, MAX_COORD),
                "direction": [x / norm for x in d], "fov": _number(msg, "fov", 1.0, 179.0),
                "viewport": [int(vp[0]), int(vp[1])], "far": _number(msg, "far", 1.0, 1e6)}
    if kind in ("have", "release"):
        return {"type": kind, "tiles": _tiles(msg)}
    return {"type": "ping"}


def make_hello(world: str | None, have=()) -> bytes:
    return pack({"type": "hello", "version": PROTOCOL_VERSION, "world": world, "have": [list(t) for t in have]})


def make_camera(seq: int, position, direction, fov: float, viewport, far: float) -> bytes:
    return pack({"type": "camera", "seq": int(seq), "position": [float(x) for x in position],
                 "direction": [float(x) for x in direction], "fov": float(fov),
                 "viewport": [int(viewport[0]), int(viewport[1])], "far": float(far)})


def make_error(code: str, message: str) -> bytes:
    return pack({"type": "error", "code": code, "message": message})
