import math

import msgpack
import pytest

from shared.wire import protocol as P
from shared.wire.messages import CameraView, TileRef


def test_round_trip_of_client_frames():
    h = P.parse_client(P.make_hello("mixed-300", have=[TileRef(0, 1, 2, "far")]))
    assert h == {"type": "hello", "version": 1, "world": "mixed-300", "have": [TileRef(0, 1, 2, "far")]}
    c = P.parse_client(P.make_camera(3, CameraView((1, 2, 3), (0, 0, -2), 60, (1024, 768), 2000)))
    assert isinstance(c["camera"], CameraView) and c["seq"] == 3
    assert list(c["camera"].direction) == [0.0, 0.0, -1.0] and c["camera"].viewport == (1024, 768)


def test_tile_entries_are_typed_refs_and_three_element_entries_mean_every_kind():
    frame = P.make_tiles("release", [TileRef(1, -2, 3, "horizon")])
    assert P.parse_client(frame)["tiles"] == [TileRef(1, -2, 3, "horizon")]
    legacy = P.parse_client(P.pack({"type": "have", "tiles": [[0, 4, 5]]}))["tiles"]
    assert legacy == [TileRef(0, 4, 5, k) for k in ("instances", "far", "horizon")]
    with pytest.raises(P.ProtocolError, match="kind"):
        P.parse_client(P.pack({"type": "have", "tiles": [[0, 4, 5, "meadow"]]}))


@pytest.mark.parametrize("frame,code", [
    (b"\xc1", "bad_msgpack"),
    (msgpack.packb([1, 2]), "not_a_map"),
    (msgpack.packb({"type": "dance"}), "unknown_type"),
    (msgpack.packb({"type": "hello", "version": 99}), "bad_version"),
    (P.pack({"type": "camera", "position": [0, 0, math.nan], "direction": [0, 0, 1], "fov": 60,
             "viewport": [10, 10], "far": 100}), "bad_value"),
    (P.pack({"type": "camera", "position": [1e9, 0, 0], "direction": [0, 0, 1], "fov": 60,
             "viewport": [10, 10], "far": 100}), "bad_value"),
    (P.pack({"type": "camera", "position": [0, 0, 0], "direction": [0, 0, 0], "fov": 60,
             "viewport": [10, 10], "far": 100}), "bad_value"),
    (P.pack({"type": "camera", "position": "here", "direction": [0, 0, 1], "fov": 60,
             "viewport": [10, 10], "far": 100}), "bad_field"),
    (P.pack({"type": "camera", "position": [0, 0, 0], "direction": [0, 0, 1], "fov": True,
             "viewport": [10, 10], "far": 100}), "bad_field"),
    (P.pack({"type": "have", "tiles": [[0, 1]]}), "bad_field"),
    (b"x" * (P.MAX_CLIENT_FRAME + 1), "too_big"),
    ("text", "not_binary"),
])
def test_malformed_frames_have_codes(frame, code):
    with pytest.raises(P.ProtocolError) as err:
        P.parse_client(frame)
    assert err.value.code == code


@pytest.mark.parametrize("asset, size", [("0123456789abcdef" * 4, 300_000), (None, 12), ("ab" * 8, 0)])
def test_pre_encoded_tile_frame_is_the_frame_a_packed_dict_gives(asset, size):
    """A tile frame built from a shared body is byte for byte the frame the server packed per send
    before, so it decodes to the same message (every field, the payload's bytes)."""
    data = bytes(range(256)) * (size // 256) + b"x" * (size % 256)
    key, dist = (2, -3, 7), 123.4567
    old = P.pack({"type": "tile", "seq": 41, "key": list(key), "kind": "far", "lod": 2,
                  "distance": round(dist, 2), "asset": asset, "data": data})
    body = P.tile_body(asset, data)
    frame = P.make_tile(41, key, "far", 2, dist, body)
    assert frame == old
    msg = P.unpack(frame)
    assert msg == {"type": "tile", "seq": 41, "key": [2, -3, 7], "kind": "far", "lod": 2,
                   "distance": 123.46, "asset": asset, "data": data}
    assert P.body_payload(body, len(data)) == data
    # one body, many clients: only the head differs
    other = P.unpack(P.make_tile(7, key, "far", 3, 9.0, body))
    assert other["seq"] == 7 and other["lod"] == 3 and other["data"] == data
