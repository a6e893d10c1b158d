"""Tiles that went missing are asked for again: the policy's tries and delays, and a real server
sending again a tile the client could not decode."""
import pytest

import client.decode as decode
from client.app import ForestClient
from client.camera_path import CameraPath
from client.retry import RetryPolicy
from tests.client.test_client_stream import settle


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_delays_double_while_nothing_arrives_and_start_again_after():
    clock = Clock()
    p = RetryPolicy(first_delay=0.5, max_delay=2.0, clock=clock)
    assert not p.due(), "nothing missing: no re-ask"
    waits = []
    for _ in range(4):
        p.ask_later()
        start = clock.t
        while not p.due():
            clock.t += 0.25
        waits.append(clock.t - start)
    assert waits == [0.5, 1.0, 2.0, 2.0], "doubling, capped"
    p.arrived()
    p.ask_later()
    clock.t += 0.5
    assert p.due() and not p.due(), "after a tile arrived the first delay again; a re-ask is spent once"


def test_a_tile_is_given_up_after_its_tries():
    p = RetryPolicy(max_tries=3, clock=Clock())
    assert p.decode_failed("a") and p.decode_failed("a") and not p.decode_failed("a")
    assert p.given_up == {"a"} and p.decode_failed("b")
    with pytest.raises(ValueError, match="max_tries"):
        RetryPolicy(max_tries=0)
    with pytest.raises(ValueError, match="first_delay"):
        RetryPolicy(first_delay=3.0, max_delay=1.0)


@pytest.mark.parametrize("fail_times", [1, 99])
def test_a_tile_that_failed_to_decode_comes_again_or_is_given_up(server, gl_ctx, tmp_path, monkeypatch, fail_times):
    real, failed = decode.decode_tile, []

    def flaky(world, heights, coarse, fills, surface_clouds, ref, *rest):
        if (not failed or ref == failed[0]) and len(failed) < fail_times:
            failed.append(ref)
            raise ValueError("corrupt payload (test)")
        return real(world, heights, coarse, fills, surface_clouds, ref, *rest)

    monkeypatch.setattr(decode, "decode_tile", flaky)
    c = ForestClient(server.url, gl_ctx, cache_dir=str(tmp_path))
    try:
        c.wait_ready(timeout=300)
        cam = CameraPath.load("mixed-300").camera(c.scene.world, 0.15)
        settle(c, cam, timeout=90)   # a tile never sent again would time this out
        ref = failed[0]
        assert [r for r, _ in c.decoder.errors] == failed
        if fail_times == 1:
            assert ref in c.scene.tiles and c.retry.failures == {ref: 1}, "released, sent again, decoded"
        else:
            assert len(failed) == c.retry.max_tries and c.retry.given_up == {ref} and ref not in c.scene.tiles
    finally:
        c.close()
