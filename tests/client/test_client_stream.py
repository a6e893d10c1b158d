"""The client against a real server on loopback: tiles in, pixels out, restarts, memory."""
import time

import numpy as np
import pytest

from client.app import ForestClient
from client.camera_path import CameraPath
from client.renderer import DEBUG_COLORS, RenderOptions
from shared.render.camera import Camera
from shared.render.lighting import Light
from shared.gl.target import OffscreenTarget

SIZE = (200, 150)
FAR = 400.0  # near, middle and far tiles, and slices from the middle ring on (83 m at 200 x 150)


@pytest.fixture(scope="module")
def client(server, gl_ctx, tmp_path_factory):
    c = ForestClient(server.url, gl_ctx, cache_dir=str(tmp_path_factory.mktemp("client-cache")))
    c.wait_ready(timeout=300)
    yield c
    c.close()


def settle(client, cam, far=FAR, timeout=240):
    deadline = time.time() + timeout
    client.update(cam, SIZE, far)
    while not client.complete():
        assert time.time() < deadline, "tiles did not arrive in time"
        time.sleep(0.05)
        client.update(cam, SIZE, far)


def render(client, gl_ctx, cam, opt=None):
    opt = opt or RenderOptions()
    with OffscreenTarget(gl_ctx, SIZE, samples=0) as t:
        t.use(clear=(0, 0, 0, 1))
        st = client.render(cam, Light(), SIZE[0] / SIZE[1], opt, SIZE[1] / (2 * np.tan(np.radians(cam.fov) / 2)))
        return t.read(), st


def test_client_draws_streamed_tiles_along_a_path(client, gl_ctx):
    path = CameraPath.load("mixed-300")
    world = client.scene.world
    for t in (0.15, 0.6):
        cam = path.camera(world, t)
        settle(client, cam)
        img, st = render(client, gl_ctx, cam)
        kinds = {k[3] for k, _, _ in client.scene.wanted}
        assert "instances" in kinds
        assert sum(st.plants.values()) > 100, st.plants
        rgb = img[..., :3].astype(float)
        assert rgb.std() > 10, "frame is flat"
        greenish = (rgb[..., 1] > rgb[..., 2] + 5).mean()
        assert greenish > 0.15, f"too little vegetation on screen: {greenish:.2f}"
        n_species = len(client.renderer.species)
        # per species: geometry (bark, leaves) for near + band, one draw per cloud chain level; plus the sky
        levels = len(client.renderer.species[0].chain)
        bound = st.tiles["far"] + st.tiles["horizon"] + st.tiles["terrain"] + (2 + levels) * n_species + 1
        assert st.draw_calls <= bound, (st.draw_calls, bound)


def test_lod_colours_where_the_selection_put_them(client, gl_ctx):
    world = client.scene.world
    from shared.world.terrain import height
    pos = np.array([0.0, 0.0, -100.0])
    pos[1] = float(height(world, pos[0], pos[2])) + 25.0
    target = np.array([0.0, float(height(world, 0.0, 60.0)), 60.0])
    cam = Camera(position=pos, target=target, fov=60, near=0.2, far=FAR)
    settle(client, cam)
    lods = {lod for _, lod, _ in client.scene.wanted}
    # slices right after the near ring; the base tiles the slice band meets come as plants and slices
    assert {0, 3} <= lods, f"the selection should hold near and slice tiles: {lods}"
    kinds = {}
    for k, _, _ in client.scene.wanted:
        kinds.setdefault(k.key, set()).add(k.kind)
    assert any(v == {"instances", "horizon"} for v in kinds.values()), kinds
    img, st = render(client, gl_ctx, cam, RenderOptions(debug_lod=True, fog_density=0.0))
    rgb = img[..., :3].astype(float)

    def mask(*names):
        return np.any([np.abs(rgb - np.array(DEBUG_COLORS[n]) * 255 * 0.85).max(axis=2) < 60 for n in names], axis=0)

    # distant tiles (far tiles and slices) at the top of the picture, the middle ring below them
    distant, middle = mask("far", "horizon"), mask("middle")
    assert distant.mean() > 0.002 and middle.mean() > 0.01, (distant.mean(), middle.mean())
    far_rows, mid_rows = np.flatnonzero(distant.any(axis=1)), np.flatnonzero(middle.any(axis=1))
    assert np.median(far_rows) < np.median(mid_rows), "far tiles must lie beyond the middle ring"


def test_memory_stays_bounded_on_a_long_flight(server, gl_ctx, tmp_path):
    c = ForestClient(server.url, gl_ctx, world="endless", cache_dir=str(tmp_path), memory_bytes=24 << 20)
    try:
        c.wait_ready(timeout=300)
        seen = []
        for i in range(8):
            x = 250.0 * i
            cam = Camera(position=(x, 40.0, 0.0), target=(x + 50, 30.0, 10.0), fov=60, near=0.5, far=160)
            settle(c, cam, far=160.0)
            wanted = sum(c.scene.tiles[k].nbytes for k, _, _ in c.scene.wanted if k in c.scene.tiles)
            seen.append((c.scene.bytes, len(c.scene.tiles), wanted))
            assert c.scene.bytes <= max(24 << 20, wanted) + (4 << 20), seen[-1]
        assert seen[-1][1] <= 3 * max(s[1] for s in seen[:3]) + 10, seen
    finally:
        c.close()


def test_client_survives_a_server_restart(gl_ctx, tmp_path):
    from conftest import Server
    srv = Server(str(tmp_path / "cache"))
    c = ForestClient(srv.url, gl_ctx, cache_dir=str(tmp_path / "client"))
    try:
        c.wait_ready(timeout=300)
        cam = Camera(position=(0.0, 20.0, 0.0), target=(30.0, 10.0, 30.0), fov=60, near=0.5, far=140)
        settle(c, cam, far=140.0)
        port = srv.port
        srv.stop()
        time.sleep(1.0)
        c.update(cam, SIZE, 140.0)
        srv = Server(str(tmp_path / "cache"), port=port)
        cam2 = Camera(position=(60.0, 20.0, 0.0), target=(90.0, 10.0, 30.0), fov=60, near=0.5, far=140)
        settle(c, cam2, far=140.0, timeout=120)
        assert c.stream.connects >= 2
        img, st = render(c, gl_ctx, cam2)
        assert sum(st.plants.values()) > 0
    finally:
        c.close()
        srv.stop()
