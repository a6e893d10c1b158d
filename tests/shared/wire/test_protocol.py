import math

import msgpack
import pytest

from shared.wire import protocol as P


def test_round_trip_of_client_frames():
    h = P.parse_client(P.make_hello("mixed-300", have=[(0, 1, 2)]))
    assert h == {"type": "hello", "version": 1, "world": "mixed-300", "have": [(0, 1, 2)]}
    c = P.parse_client(P.make_camera(3, (1, 2, 3), (0, 0, -2), 60, (1024, 768), 2000))
    assert c["direction"] == [0.0, 0.0, -1.0] and c["seq"] == 3 and c["viewport"] == [1024, 768]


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
