"""Baked visibility (sky and sun) and translucency, in pixels."""
import json

import numpy as np
import pytest

from server.bake.cloud_baker import build_cloud
from shared.cloud.asset import BillboardCloud
from shared.gl.target import OffscreenTarget
from shared.plant.generator import generate
from shared.plant.model import LEAF, Material, PlantModel
from shared.render.camera import Camera
from shared.render.lighting import Light
from shared.render.passes.billboards import BillboardPass
from shared.render.passes.geometry import GeometryPass
from shared.render.visibility import (
    VisibilityBaker,
    decode,
    fit_weights,
    visibility_directions,
)
from shared.wire import npzio

SUN = np.array([1.0, 0.25, 0.0]) / np.linalg.norm([1.0, 0.25, 0.0])   # low, from +x
LUM = np.array([0.2126, 0.7152, 0.0722])


def leaf_texture():
    tex = np.zeros((16, 16, 4), np.uint8)
    tex[..., :3] = (90, 170, 60)
    tex[..., 3] = 255
    return tex


def crown(n: int = 1500, seed: int = 3) -> PlantModel:
    """A ball of radius 1 of small leaves at random places and angles: a crown without branches."""
    rng = np.random.default_rng(seed)
    centres = rng.normal(size=(n, 3))
    centres *= (rng.random(n) ** (1 / 3) / np.linalg.norm(centres, axis=1))[:, None]
    normals = rng.normal(size=(n, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    u = np.cross(normals, rng.normal(size=(n, 3)))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(normals, u)
    s = 0.09
    pos = np.stack([centres - s * u - s * v, centres + s * u - s * v, centres + s * u + s * v,
                    centres - s * u + s * v], 1).reshape(-1, 3)
    tris = (np.array([[0, 1, 2], [0, 2, 3]])[None] + 4 * np.arange(n)[:, None, None]).reshape(-1, 3)
    return PlantModel(positions=pos, normals=np.repeat(normals, 4, 0), uvs=np.tile([[0, 0], [1, 0], [1, 1], [0, 1]], (n, 1)),
                      triangles=tris, material=np.zeros(len(tris)), branch=np.zeros(len(tris)), parent=[-1], level=[0],
                      base=[[0, -1, 0]], axis=[[0, 1, 0]],
                      materials=(Material("leaf", LEAF, leaf_texture(), translucency=0.5),))


def side_camera():
    """Looks at the ball along -z: the sun (+x) lights its right half."""
    return Camera(position=(0.0, 0.0, 6.0), target=(0.0, 0.0, 0.0), near=0.5, far=20.0, ortho_height=1.2)


def halves(img):
    """Mean luminance of the covered pixels of the left and right thirds."""
    w = img.shape[1]
    lum = img[..., :3] @ LUM
    cov = img[..., 3] > 127
    left, right = cov.copy(), cov.copy()
    left[:, w // 3:] = False
    right[:, :2 * w // 3] = False
    return lum[left].mean(), lum[right].mean()


def render(ctx, draw, size=128):
    with OffscreenTarget(ctx, (size, size)) as t:
        t.use()
        draw()
        return t.read()


@pytest.fixture(scope="module")
def ball(gl_ctx):
    m = crown()
    return m, build_cloud(m, ctx=gl_ctx, n_billboards=24, atlas_size=512)


def test_fit_recovers_a_linear_visibility():
    d = visibility_directions()
    assert d.shape == (16, 3) and np.all(d[:, 1] > 0) and np.allclose(np.linalg.norm(d, axis=1), 1)
    v = 0.4 + 0.3 * d[:, 0] - 0.2 * d[:, 2]
    assert np.allclose(v @ fit_weights(d), [0.4, 0.3, -0.2])
    with pytest.raises(ValueError, match="n 2"):
        visibility_directions(2)


def test_a_point_inside_a_crown_sees_less_than_one_on_its_surface(gl_ctx):
    m = crown()
    baker = VisibilityBaker(gl_ctx, m)
    try:
        vis = decode(baker.at_points(np.array([[0.0, 0.0, 0.0], [0.0, 1.05, 0.0], [1.05, 0.0, 0.0], [-1.05, 0.0, 0.0]])))
    finally:
        baker.release()
    centre, top, east, west = vis
    assert centre[0] < 0.5 * top[0], "the sky is hidden from the middle of the crown"
    assert east[1] > 0.3 and west[1] < -0.3, "the gradient points out of the crown"
    # a sun from +x: the east point sees it, the west one, behind the crown, does not
    assert east[0] + east[1] > 0.9 and west[0] + west[1] < 0.3, (east, west)


def test_occlusion_darkens_the_crown_away_from_the_sun_on_cloud_and_geometry(gl_ctx, ball):
    m, cloud = ball
    light = Light(sun_dir=SUN)
    cam = side_camera()
    bp = BillboardPass(gl_ctx)
    lit, flat = bp.upload(cloud), bp.upload(BillboardCloud(**{**_fields(cloud), "visibility": None}))
    geo, geo_flat = GeometryPass(gl_ctx), GeometryPass(gl_ctx, visibility=False)
    g, gf = geo.upload(m), geo_flat.upload(m)
    try:
        imgs = {"cloud": render(gl_ctx, lambda: bp.draw(lit, cam, light, 1.0)),
                "cloud flat": render(gl_ctx, lambda: bp.draw(flat, cam, light, 1.0)),
                "geometry": render(gl_ctx, lambda: geo.draw(g, cam, light, 1.0)),
                "geometry flat": render(gl_ctx, lambda: geo_flat.draw(gf, cam, light, 1.0))}
    finally:
        bp.release_all()
        geo.release_all()
        geo_flat.release_all()
    ratio = {k: np.divide(*halves(img)[::-1]) for k, img in imgs.items()}  # sunlit / far side
    for kind in ("cloud", "geometry"):
        assert ratio[kind] > 1.35, f"{kind}: the side away from the sun is darker ({ratio})"
        assert ratio[kind] > 1.3 * ratio[kind + " flat"], f"{kind}: darker than without visibility ({ratio})"
    # and they darken alike: the same ratio within a third
    assert abs(np.log(ratio["cloud"] / ratio["geometry"])) < np.log(1.35), ratio


def _fields(cloud):
    return {k: getattr(cloud, k) for k in BillboardCloud._ARRAYS} | {"meta": cloud.meta}


def test_translucency_lights_a_leaf_from_behind(gl_ctx):
    tex = leaf_texture()

    def card(translucency, blocker=False):
        pos = [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]
        tris, mats = [[0, 1, 2], [0, 2, 3]], [0, 0]
        if blocker:  # a second leaf between the first and the sun
            pos += [[-1.5, -1.5, -0.5], [1.5, -1.5, -0.5], [1.5, 1.5, -0.5], [-1.5, 1.5, -0.5]]
            tris += [[4, 5, 6], [4, 6, 7]]
            mats += [1, 1]
        n = len(pos)
        return PlantModel(positions=pos, normals=np.tile([0, 0, 1.0], (n, 1)), uvs=np.tile([[0, 0], [1, 0], [1, 1], [0, 1]], (n // 4, 1)),
                          triangles=tris, material=mats, branch=np.zeros(len(tris)), parent=[-1], level=[0],
                          base=[[0, 0, 0]], axis=[[0, 1, 0]],
                          materials=(Material("leaf", LEAF, tex, translucency=translucency),
                                     Material("other", LEAF, tex, translucency=0.0)))

    # the eye in front (+z), a low sun behind the leaf (-z)
    light = Light(sun_dir=(0.0, 0.3, -1.0))
    cam = Camera(position=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), near=0.5, far=20.0, ortho_height=1.0)

    def brightness(model):
        geo = GeometryPass(gl_ctx)
        try:
            gpu = geo.upload(model)
            img = render(gl_ctx, lambda: geo.draw(gpu, cam, light, 1.0), size=32)
        finally:
            geo.release_all()
        return (img[8:24, 8:24, :3] @ LUM).mean()

    glow, dull, shaded = brightness(card(0.5)), brightness(card(0.0)), brightness(card(0.5, blocker=True))
    assert glow > dull + 25, (glow, dull)
    assert shaded < glow - 15, f"a leaf in another's shadow glows less ({shaded} vs {glow})"


def test_visibility_atlas_present_and_the_right_size(ball):
    _, cloud = ball
    assert cloud.has_visibility and cloud.visibility.shape == cloud.color.shape
    assert np.array_equal(cloud.visibility[..., 3], cloud.color[..., 3])
    inside = cloud.color[..., 3] > 0
    assert cloud.visibility[inside, 0].std() > 10, "not one flat value"
    with pytest.raises(ValueError, match="visibility atlas must match"):
        BillboardCloud(**{**_fields(cloud), "visibility": np.zeros((3, 3, 4), np.uint8)})
    bad = cloud.visibility.copy()
    bad[..., 3] = 7
    with pytest.raises(ValueError, match="alpha"):
        BillboardCloud(**{**_fields(cloud), "visibility": bad})


def test_format_2_clouds_still_load(gl_ctx):
    cloud = build_cloud(generate("fern"), ctx=gl_ctx, n_billboards=4, atlas_size=64)
    z = dict(npzio.loads(cloud.to_bytes()))
    header = json.loads(bytes(z.pop("header")).decode())
    header["version"] = 2
    z.pop("visibility")
    old = BillboardCloud.from_bytes(npzio.dumps({"header": np.frombuffer(json.dumps(header).encode(), np.uint8), **z}))
    assert not old.has_visibility and old.visibility.shape == (1, 1, 4)
    assert old.back.tobytes() == cloud.back.tobytes()
    again = BillboardCloud.from_bytes(cloud.to_bytes())
    assert again.visibility.tobytes() == cloud.visibility.tobytes()
