"""Tiles that went missing are asked for again: the policy's tries and delays, and a real server
sending again a tile the client could not decode, or one it was too busy to bake."""
import time

import numpy as np
import pytest

import client.decode as decode
from client.app import ForestClient
from client.camera_path import CameraPath
from client.retry import RetryPolicy
from tests.client.test_client_stream import FAR, SIZE, settle


class Clock:
    def __init__(self, t=100.0):
        self.t = t

    def __call__(self):
        return self.t


def wait_due(p, clock, step=0.25):
    start = clock.t
    while not p.due():
        clock.t += step
    return clock.t - start


def test_delays_double_until_the_camera_moves_and_wait_for_a_quiet_stream():
    clock = Clock()
    p = RetryPolicy(first_delay=0.5, max_delay=2.0, quiet=1.0, clock=clock)
    assert not p.due(), "nothing missing: no re-ask"
    waits = []
    for _ in range(4):
        p.ask_later()
        waits.append(wait_due(p, clock))
    assert waits == [0.5, 1.0, 2.0, 2.0] and p.asked == 4, "doubling, capped"
    p.camera_moved()
    p.ask_later()
    p.arrived("t")                # a tile still streaming: the re-ask waits for a quiet second
    assert wait_due(p, clock) == 1.0
    p.camera_moved()
    p.ask_later()
    p.camera_moved()              # a move does not drop a re-ask already due
    assert wait_due(p, clock) == 0.5 and not p.due(), "spent once"


def test_a_tile_is_given_up_after_its_tries_in_a_row():
    p = RetryPolicy(max_tries=3, clock=Clock())
    assert p.decode_failed("a") and p.decode_failed("a")
    p.arrived("a")                # decoded in between: its count starts again
    assert p.decode_failed("a") and p.decode_failed("a") and not p.decode_failed("a")
    assert p.given_up == {"a"} and p.decode_failed("b")
    with pytest.raises(ValueError, match="max_tries"):
        RetryPolicy(max_tries=0)
    with pytest.raises(ValueError, match="first_delay"):
        RetryPolicy(first_delay=3.0, max_delay=1.0)
    with pytest.raises(ValueError, match="quiet"):
        RetryPolicy(quiet=-1.0)


@pytest.fixture
def flaky_client(server, gl_ctx, tmp_path, monkeypatch, request):
    """A client whose first tile (and, ``fail_times`` > 1, that tile again and again) fails to decode."""
    real, failed = decode.decode_tile, []
    fail_times = request.param

    def flaky(world, heights, coarse, fills, surface_clouds, ref, *rest):
        if (not failed or ref == failed[0]) and len(failed) < fail_times:
            failed.append(ref)
            raise ValueError("corrupt payload (test)")
        return real(world, heights, coarse, fills, surface_clouds, ref, *rest)

    monkeypatch.setattr(decode, "decode_tile", flaky)
    c = ForestClient(server.url, gl_ctx, cache_dir=str(tmp_path))
    c.wait_ready(timeout=300)
    c.retry.quiet = 0.2
    yield c, failed, fail_times
    c.close()


@pytest.mark.parametrize("flaky_client", [1, 99], indirect=True)
def test_a_tile_that_failed_to_decode_comes_again_or_is_given_up(flaky_client):
    c, failed, fail_times = flaky_client
    cam = CameraPath.load("mixed-300").camera(c.scene.world, 0.15)
    settle(c, cam, timeout=90)   # a tile never sent again would time this out
    ref = failed[0]
    assert [r for r, _ in c.decoder.errors] == failed
    if fail_times == 1:
        assert ref in c.scene.tiles and c.retry.failures == {} and c.retry.asked >= 1, "released, sent again, decoded"
    else:
        assert len(failed) == c.retry.max_tries and c.retry.given_up == {ref} and ref not in c.scene.tiles


@pytest.mark.parametrize("flaky_client", [0], indirect=True)
def test_a_busy_server_is_asked_again_with_the_same_camera(flaky_client):
    c, _, _ = flaky_client
    cam = CameraPath.load("mixed-300").camera(c.scene.world, 0.15)
    settle(c, cam, timeout=90)
    clock = Clock(time.monotonic())   # on from the real clock the tiles arrived by
    c.retry.clock = clock
    seq = c.camera_seq
    real_poll = c.stream.poll
    c.stream.poll = lambda: [{"type": "error", "code": "busy", "message": "tile 0/1/1 far: busy (test)"}]
    c.update(cam, SIZE, FAR)
    c.stream.poll = real_poll
    assert c.camera_seq == seq, "not at once"
    clock.t += 1.5
    c.update(cam, SIZE, FAR)
    assert c.camera_seq == seq + 1 and np.allclose(c._last_cam.position, cam.position), "the same camera again"
