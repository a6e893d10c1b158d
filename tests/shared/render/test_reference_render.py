"""Real pixels from the reference renderer, headless through EGL."""
import numpy as np
import pytest

from shared.render.camera import Camera
from shared.plant.generator import generate
from shared.render.lighting import Light
from shared.plant.model import BARK, LEAF, Material, PlantModel
from shared.render.reference import render_model, render_views
from shared.plant.species import PRESETS

SIZE = 192


def coverage(img):
    return float((img[..., 3] > 127).mean())


def mean_rgb(img):
    mask = img[..., 3] > 200
    assert mask.sum() > 50, "almost nothing drawn"
    return img[..., :3][mask].astype(float).mean(0)


@pytest.mark.parametrize("name", list(PRESETS))
def test_preset_renders(gl_ctx, name):
    m = generate(name, seed=1, detail=0.5)
    views = render_views(m, size=SIZE, ctx=gl_ctx, views=("front", "top"))
    for view, img in views.items():
        assert 0.03 < coverage(img) < 0.8, (view, coverage(img))
    leaves = render_views(m, size=SIZE, ctx=gl_ctx, views=("front",), only=LEAF)["front"]
    r, g, b = mean_rgb(leaves)
    assert g > r and g > b, f"leaves not green: {r:.0f} {g:.0f} {b:.0f}"
    bark = render_views(m, size=SIZE, ctx=gl_ctx, views=("front",), only=BARK)["front"]
    r, g, b = mean_rgb(bark)
    if PRESETS[name].bark in ("oak", "conifer", "shrub"):
        assert r > g > b, f"bark not brown: {r:.0f} {g:.0f} {b:.0f}"
    elif PRESETS[name].bark == "birch":
        assert min(r, g, b) > 110, "birch bark should be light"


def test_imported_oak_renders(gl_ctx, ez_tree_dir):
    from shared.plant.importer import load_model

    m = load_model(ez_tree_dir / "oak_large.obj")
    img = render_views(m, size=SIZE, ctx=gl_ctx, views=("three_quarter",))["three_quarter"]
    assert 0.05 < coverage(img) < 0.8
    r, g, b = mean_rgb(render_views(m, size=SIZE, ctx=gl_ctx, views=("front",), only=LEAF)["front"])
    assert g > r and g > b
    r, g, b = mean_rgb(render_views(m, size=SIZE, ctx=gl_ctx, views=("front",), only=BARK)["front"])
    assert r > b and g > b


def single_leaf() -> PlantModel:
    """One leaf quad in the z = 0 plane, normal +Z, fully opaque texture."""
    tex = np.zeros((8, 8, 4), np.uint8)
    tex[..., 1], tex[..., 0], tex[..., 3] = 160, 70, 255
    pos = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    return PlantModel(
        positions=pos, normals=np.tile([0, 0, 1.0], (4, 1)), uvs=[[0, 0], [1, 0], [1, 1], [0, 1]],
        triangles=[[0, 1, 2], [0, 2, 3]], material=[0, 0], branch=[0, 0], parent=[-1], level=[0],
        base=[[0, 0, 0]], axis=[[0, 1, 0]],
        materials=(Material("leaf", LEAF, tex, translucency=0.6),))


def leaf_brightness(gl_ctx, sun, sun_color=(1.0, 1.0, 1.0)):
    cam = Camera(position=(0, 0, 5), target=(0, 0, 0), fov=30)
    img = render_model(single_leaf(), {"v": cam}, (64, 64), ctx=gl_ctx,
                       light=Light(sun_dir=sun, sun_color=sun_color))["v"]
    return mean_rgb(img).mean()


def test_backlit_leaf_is_translucent(gl_ctx):
    front = leaf_brightness(gl_ctx, (0, 0, 1))
    back = leaf_brightness(gl_ctx, (0, 0, -1))
    ambient_only = leaf_brightness(gl_ctx, (0, 0, -1), sun_color=(0, 0, 0))
    assert ambient_only < back < front, (ambient_only, back, front)


def test_two_sided_leaf_lit_from_both_faces(gl_ctx):
    # Seen from behind with the sun behind the viewer, the flipped normal faces the
    # sun: as bright as the front seen with the sun behind that viewer.
    cam = Camera(position=(0, 0, -5), target=(0, 0, 0), fov=30)
    img = render_model(single_leaf(), {"v": cam}, (64, 64), ctx=gl_ctx, light=Light(sun_dir=(0, 0, -1)))["v"]
    assert abs(mean_rgb(img).mean() - leaf_brightness(gl_ctx, (0, 0, 1))) < 3


def test_orthographic_and_perspective_differ(gl_ctx):
    m = generate("fern", seed=2)
    persp = render_views(m, size=128, ctx=gl_ctx, views=("three_quarter",))["three_quarter"]
    ortho = render_views(m, size=128, ctx=gl_ctx, views=("three_quarter",), ortho=True)["three_quarter"]
    assert coverage(ortho) > 0.02 and coverage(persp) > 0.02
    assert np.abs(persp.astype(int) - ortho.astype(int)).mean() > 1.0
