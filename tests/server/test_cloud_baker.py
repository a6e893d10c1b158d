"""Billboard clouds end to end: plan, bake, atlas contents, rendering, export."""
import io

import numpy as np
import pytest
import trimesh

from server.bake.cloud_baker import build_cloud, build_params
from shared.cloud.billboards import billboards_for_box, plan_billboards
from shared.cloud.boxes import OrientedBox
from shared.render.camera import Camera
from shared.cloud.asset import BillboardCloud, cloud_id
from shared.plant.generator import generate
from shared.render.lighting import Light
from shared.plant.model import BARK, LEAF, Material, PlantModel
from shared.render.passes.billboards import BillboardPass
from shared.gl.target import OffscreenTarget
from shared.render.reference import render_model
from shared.wire import npzio


def leaf_card(tex_alpha) -> PlantModel:
    tex = np.zeros((64, 64, 4), np.uint8)
    tex[..., :3] = (60, 160, 40)
    tex[..., 3] = tex_alpha
    pos = np.array([[-1, -1.5, 0], [1, -1.5, 0], [1, 1.5, 0], [-1, 1.5, 0]], float)
    return PlantModel(positions=pos, normals=np.tile([0, 0, 1.0], (4, 1)), uvs=[[0, 0], [1, 0], [1, 1], [0, 1]],
                      triangles=[[0, 1, 2], [0, 2, 3]], material=[0, 0], branch=[0, 0], parent=[-1], level=[0],
                      base=[[0, 0, 0]], axis=[[0, 1, 0]], materials=(Material("leaf", LEAF, tex, translucency=0.5),))


def f_shape():
    a = np.zeros((64, 64), np.uint8)
    a[4:60, 8:18] = 255
    a[4:14, 8:50] = 255
    a[28:36, 8:38] = 255
    return a


def bark_model(mesh: trimesh.Trimesh, base) -> PlantModel:
    """``mesh`` as a one-branch plant of plain brown bark growing up from ``base``."""
    tex = np.full((8, 8, 4), 255, np.uint8)
    tex[..., :3] = (150, 110, 70)
    n = len(mesh.faces)
    return PlantModel(positions=mesh.vertices, normals=mesh.vertex_normals, uvs=np.zeros((len(mesh.vertices), 2)),
                      triangles=mesh.faces, material=np.zeros(n), branch=np.zeros(n), parent=[-1], level=[0],
                      base=[base], axis=[[0, 1, 0]], materials=(Material("bark", BARK, tex),))


def sphere_model() -> PlantModel:
    """An ellipsoid with distinct axes, so its box (and crossed planes) align with x, y, z."""
    s = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    s.apply_scale([1.0, 0.85, 0.7])
    return bark_model(s, [0, -1, 0])


def draw_cloud(ctx, cloud, cam, light=None, mode="normal", cutoff=0.5, size=128):
    bp = BillboardPass(ctx)
    gpu = bp.upload(cloud)
    with OffscreenTarget(ctx, (size, size)) as t:
        t.use()
        bp.draw(gpu, cam, light or Light(), 1.0, mode=mode, alpha_cutoff=cutoff)
        img = t.read()
    bp.release_all()
    return img


def test_flat_box_one_billboard_chunky_box_three():
    axes = np.eye(3)
    flat = OrientedBox(center=np.zeros(3), axes=axes, half_extents=np.array([2.0, 1.0, 0.05]))
    cube = OrientedBox(center=np.zeros(3), axes=axes, half_extents=np.array([1.0, 0.9, 0.8]))
    tris = np.arange(10)
    cent = np.random.default_rng(0).normal(size=(10, 3))
    one = billboards_for_box(flat, 0, tris, cent)
    three = billboards_for_box(cube, 1, tris, cent)
    assert len(one) == 1 and len(three) == 3
    assert np.allclose(np.abs(one[0].normal), [0, 0, 1])
    normals = np.array([p.normal for p in three])
    assert np.allclose(np.abs(normals @ normals.T), np.eye(3), atol=1e-9), "crossed planes are perpendicular"
    for p in three:
        assert np.allclose(p.corners.mean(0), 0)


def test_baked_atlas_is_transparent_outside_and_coloured_inside(gl_ctx):
    cloud = build_cloud(leaf_card(f_shape()), ctx=gl_ctx, method="kmeans", n_billboards=1, atlas_size=256)
    assert cloud.n_billboards == 1
    a = cloud.color[..., 3]
    # Everything outside the one rectangle is transparent.
    u0, v0, u1, v1 = cloud.rects[0]
    h, w = a.shape
    inside_rect = np.zeros_like(a, bool)
    inside_rect[int((1 - v1) * h):int((1 - v0) * h), int(u0 * w):int(u1 * w)] = True
    assert a[~inside_rect].max() == 0
    covered = a > 0
    frac = covered[inside_rect].mean()
    assert 0.25 < frac < 0.55, "the F covers about 40% of the card"
    rgb = cloud.color[..., :3][covered].astype(float).mean(0)
    assert np.allclose(rgb, (60, 160, 40), atol=12), rgb
    # Dilation: transparent texels carry the leaf's colour, not black.
    assert cloud.color[..., :3][~covered].astype(float).mean(0)[1] > 120
    assert a[covered].min() >= 128 and a.max() < 255


def test_billboard_matches_geometry_from_front_and_back(gl_ctx):
    model = leaf_card(f_shape())
    cloud = build_cloud(model, ctx=gl_ctx, method="kmeans", n_billboards=1, atlas_size=256)
    for eye in ((0, 0, 6), (0, 0, -6), (3, 1, 5)):
        cam = Camera(position=eye, target=(0, 0, 0), fov=40)
        ref = render_model(model, {"v": cam}, (128, 128), ctx=gl_ctx)["v"]
        img = draw_cloud(gl_ctx, cloud, cam)
        a, b = ref[..., 3] > 127, img[..., 3] > 127
        assert (a & b).sum() / (a | b).sum() > 0.9, f"silhouette mismatch from {eye} (mirrored texture?)"


def test_normal_texture_encodes_left_and_right(gl_ctx):
    cloud = build_cloud(sphere_model(), ctx=gl_ctx, method="kmeans", n_billboards=3, atlas_size=256,
                        flat_threshold=0.0, crossed_triangles="all")
    assert cloud.n_billboards == 3
    # The billboard facing +Z or -Z: its u axis decides which side is "left".
    i = int(np.argmax(np.abs(cloud.normals[:, 2])))
    u0, v0, u1, v1 = cloud.rects[i]
    h, w = cloud.normal.shape[:2]
    rect = cloud.normal[int((1 - v1) * h):int((1 - v0) * h), int(u0 * w):int(u1 * w)].astype(float)
    mask = cloud.color[int((1 - v1) * h):int((1 - v0) * h), int(u0 * w):int(u1 * w), 3] > 0
    c = cloud.corners[i]
    u_axis = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
    half = rect.shape[1] // 2
    # object-space normal along the billboard's u axis, decoded, on each half
    nu = (rect[..., :3] / 127.5 - 1.0) @ u_axis
    left = nu[:, :half][mask[:, :half]].mean()
    right = nu[:, half:][mask[:, half:]].mean()
    assert left < -0.3 and right > 0.3, (left, right)


def test_moving_light_shades_normal_mapped_billboards_like_geometry(gl_ctx):
    model = sphere_model()
    cloud = build_cloud(model, ctx=gl_ctx, method="kmeans", n_billboards=3, atlas_size=256, flat_threshold=0.0,
                        crossed_triangles="all")
    cam = Camera(position=(0, 0, 6), target=(0, 0, 0), fov=30)

    def sides(img):
        m = img[..., 3] > 200
        g = img[..., :3].astype(float).mean(2)
        w = img.shape[1] // 2
        return g[:, :w][m[:, :w]].mean(), g[:, w:][m[:, w:]].mean()

    for sun in ((-1, 0.3, 0.3), (1, 0.3, 0.3)):
        lt = Light(sun_dir=sun)
        geo = sides(render_model(model, {"v": cam}, (128, 128), ctx=gl_ctx, light=lt)["v"])
        nrm = sides(draw_cloud(gl_ctx, cloud, cam, lt, "normal"))
        pre = sides(draw_cloud(gl_ctx, cloud, cam, lt, "prelit"))
        assert np.sign(geo[0] - geo[1]) == np.sign(nrm[0] - nrm[1]), "normal-mapped billboard lit from the wrong side"
        assert abs(nrm[0] - nrm[1]) > 20
        if sun[0] < 0:
            pre_left = pre
        else:
            assert np.allclose(pre, pre_left, atol=1), "pre-lit billboards must not follow the light"


def test_alpha_threshold_reveals_billboard_in_steps(gl_ctx):
    cloud = build_cloud(leaf_card(np.full((64, 64), 255, np.uint8)), ctx=gl_ctx, method="kmeans", n_billboards=1,
                        atlas_size=256)
    cam = Camera(position=(0, 0, 5), target=(0, 0, 0), fov=40)
    shown = [(draw_cloud(gl_ctx, cloud, cam, cutoff=t)[..., 3] > 127).mean() for t in (1.0, 0.9, 0.8, 0.7, 0.6, 0.5)]
    assert shown[0] == 0.0
    assert all(b > a for a, b in zip(shown, shown[1:])), shown


@pytest.mark.parametrize("method", ["hierarchy", "kmeans", "isodata", "decoret", "crossed2"])
def test_every_method_builds_a_valid_cloud(gl_ctx, method):
    m = generate("hazel", seed=1, detail=0.5)
    cloud = build_cloud(m, ctx=gl_ctx, method=method, n_billboards=16, atlas_size=256)
    assert 1 <= cloud.n_billboards <= (16 if method != "crossed2" else 2)
    assert cloud.meta["params"]["method"] == method
    assert (cloud.color[..., 3] > 0).mean() > 0.05


def test_same_inputs_same_id_and_bytes(gl_ctx):
    m = generate("fern", seed=2)
    a = build_cloud(m, ctx=gl_ctx, n_billboards=8, atlas_size=128)
    b = build_cloud(m, ctx=gl_ctx, n_billboards=8, atlas_size=128)
    assert a.id == b.id == cloud_id(m.content_hash(), build_params(n_billboards=8, atlas_size=128))
    assert a.color.tobytes() == b.color.tobytes() and a.corners.tobytes() == b.corners.tobytes()
    c = build_cloud(m, ctx=gl_ctx, n_billboards=4, atlas_size=128)
    assert c.id != a.id


def test_save_load_and_glb_export(gl_ctx, tmp_path):
    cloud = build_cloud(generate("fern"), ctx=gl_ctx, n_billboards=8, atlas_size=128)
    back = BillboardCloud.load(cloud.save(tmp_path / "c.npz"))
    assert back.meta == cloud.meta and back.color.tobytes() == cloud.color.tobytes()
    scene = trimesh.load(io.BytesIO(cloud.to_glb()), file_type="glb")
    mesh = next(iter(scene.geometry.values()))
    assert len(mesh.faces) == 2 * cloud.n_billboards
    mat = mesh.visual.material
    assert mat.baseColorTexture is not None and mat.normalTexture is not None
    assert mat.alphaMode == "MASK"
    assert np.asarray(mat.baseColorTexture).shape[:2] == cloud.color.shape[:2]
    bad = tmp_path / "bad.npz"
    bad.write_bytes(cloud.to_bytes()[:500])
    with pytest.raises(ValueError, match="billboard-cloud"):
        BillboardCloud.load(bad)


def test_bad_parameters():
    with pytest.raises(ValueError, match="method"):
        build_params(method="magic")
    with pytest.raises(ValueError, match="n_billboards"):
        build_params(n_billboards=0)
    with pytest.raises(ValueError, match="unknown"):
        build_params(colour="red")
    with pytest.raises(ValueError, match="method"):
        plan_billboards(generate("fern"), "nope", 8)


def two_sided_card() -> PlantModel:
    """A leaf card with an upper side (red, facing +z) and a lower side (blue, facing -z) in one place."""
    pos = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    red, blue = (np.zeros((8, 8, 4), np.uint8) for _ in range(2))
    red[...] = (220, 30, 30, 255)
    blue[...] = (30, 30, 220, 255)
    return PlantModel(positions=np.vstack([pos, pos]),
                      normals=np.vstack([np.tile([0, 0, 1.0], (4, 1)), np.tile([0, 0, -1.0], (4, 1))]),
                      uvs=np.tile([[0, 0], [1, 0], [1, 1], [0, 1]], (2, 1)),
                      triangles=[[0, 1, 2], [0, 2, 3], [4, 6, 5], [4, 7, 6]], material=[0, 0, 1, 1],
                      branch=[0] * 4, parent=[-1], level=[0], base=[[0, 0, 0]], axis=[[0, 1, 0]],
                      materials=(Material("upper", LEAF, red), Material("lower", LEAF, blue)))


def test_two_sided_colour_shows_the_side_that_faces_the_viewer(gl_ctx):
    cloud = build_cloud(two_sided_card(), ctx=gl_ctx, method="kmeans", n_billboards=1, atlas_size=64)
    assert cloud.two_sided and cloud.n_billboards == 1
    cov = cloud.color[..., 3] > 0
    front, back = cloud.color[..., :3][cov].mean(0), cloud.back[..., :3][cov].mean(0)
    up_is_front = cloud.normals[0][2] > 0
    seen_from_above, seen_from_below = (front, back) if up_is_front else (back, front)
    assert seen_from_above[0] > 150 > seen_from_above[2], "from above, the red upper side"
    assert seen_from_below[2] > 150 > seen_from_below[0], "from below, the blue lower side"
    assert np.array_equal(cloud.back[..., 3], cloud.color[..., 3]), "one coverage for both sides"


def two_sided_f(gl_ctx) -> BillboardCloud:
    """A one-billboard cloud of an F-shaped leaf, red on its upper (+z) side and blue below."""
    model = two_sided_card()
    for m in model.materials:
        m.texture[..., 3] = f_shape()[::8, ::8]
    return build_cloud(model, ctx=gl_ctx, method="kmeans", n_billboards=1, atlas_size=64)


def test_the_side_the_eye_sees_is_drawn_from_one_packed_atlas(gl_ctx):
    from shared.render.passes.view import view_uniforms

    cloud = two_sided_f(gl_ctx)
    assert cloud.two_sided
    single, inst = BillboardPass(gl_ctx), BillboardPass(gl_ctx, instanced=True)
    try:
        g1, g2 = single.upload(cloud), inst.upload(cloud)
        h, w = cloud.color.shape[:2]
        assert g1.textures[0].size == (2 * w, h) and g1.textures[3].size == (1, 1)  # front | back, no third
        for z in (4.0, -4.0):
            cam = Camera(position=(0, 0, z), target=(0, 0, 0), fov=50)
            pics = []
            for bp, g in ((single, g1), (inst, g2)):
                with OffscreenTarget(gl_ctx, (96, 96), samples=0) as t:
                    t.use()
                    if bp.instanced:
                        rows = np.array([[0, 0, 0, 1, 1, 0, 0.5]], np.float32)
                        bp.draw_instances(g, rows, view_uniforms(cam, Light(), 1.0, None), mode="color")
                    else:
                        bp.draw(g, cam, Light(), 1.0, mode="color")
                    pics.append(t.read())
            for img in pics:
                cov = img[..., 3] > 127
                rgb = img[..., :3][cov].astype(float).mean(0)
                assert 0.03 < cov.mean() < 0.6, "the F's coverage"
                if z > 0:
                    assert rgb[0] > 2 * rgb[2], f"from above, the red upper side, got {rgb}"
                else:
                    assert rgb[2] > 2 * rgb[0], f"from below, the blue lower side, got {rgb}"
            # the coverage is the same from either side, mirrored (the F seen from behind)
            a, b = (p[..., 3] > 127 for p in pics)
            assert (a ^ b).mean() < 0.01, "instanced and whole draws agree"
    finally:
        single.release_all()
        inst.release_all()


def test_a_two_sided_cloud_casts_its_front_coverage(gl_ctx):
    from shared.render.passes.shadow_map import ShadowMap

    cloud = two_sided_f(gl_ctx)
    one = BillboardCloud(cloud.corners, cloud.normals, cloud.clusters, cloud.rects, cloud.color, cloud.normal,
                         cloud.prelit, np.zeros((1, 1, 4), np.uint8), cloud.visibility, dict(cloud.meta))
    assert not one.two_sided
    bp, sm = BillboardPass(gl_ctx, instanced=True), ShadowMap(gl_ctx, size=128, snap_texels=8)
    try:
        maps = []
        for c in (cloud, one):
            g = bp.upload(c)
            fit = sm.fit_for((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 3.0)  # the sun straight along +z
            sm.invalidate()
            with OffscreenTarget(gl_ctx, (8, 8), samples=0) as t:  # what the map's draw binds back
                t.use()
                sm.draw(fit, ("card", id(g)), lambda f, g=g: [(g, np.array([[0, 0, 0, 1, 1, 0, 0.5]], np.float32))])
            maps.append(np.frombuffer(sm.depth.read(), np.float32).reshape(128, 128).copy())
        lit = maps[1] < 1.0
        assert 0.02 < lit.mean() < 0.5, "the F casts a shadow"
        assert np.array_equal(maps[0], maps[1]), "the packed atlas casts the front's coverage"
    finally:
        bp.release_all()
        sm.release()


def test_atlas_size_follows_the_budget(gl_ctx):
    m = generate("hazel", seed=1, detail=0.5)
    small = build_cloud(m, ctx=gl_ctx, n_billboards=2, atlas_size=1024, min_atlas_size=16, texels_across=128)
    big = build_cloud(m, ctx=gl_ctx, n_billboards=48, atlas_size=1024, min_atlas_size=16, texels_across=512)
    assert small.atlas_size[0] < big.atlas_size[0] <= 1024
    assert 0 < small.meta["atlas_fill"] <= small.meta["rect_fill"] <= 1
    # the target is met wherever the largest atlas allows it
    assert small.meta["texels_per_metre"] == pytest.approx(small.meta["texel_target"], rel=0.05)
    coarse = build_cloud(m, ctx=gl_ctx, n_billboards=2, atlas_size=256)
    assert coarse.atlas_size == (256, 256), "coarse clouds keep one common size (min = max)"


def test_format_1_clouds_still_load(gl_ctx):
    import json
    from shared.wire import npzio
    cloud = build_cloud(generate("fern"), ctx=gl_ctx, n_billboards=4, atlas_size=64)
    z = dict(npzio.loads(cloud.to_bytes()))
    header = json.loads(bytes(z.pop("header")).decode())
    header["version"] = 1
    z.pop("back")
    z.pop("visibility")
    old = npzio.dumps({"header": np.frombuffer(json.dumps(header).encode(), np.uint8), **z})
    back = BillboardCloud.from_bytes(old)
    assert not back.two_sided and back.color.tobytes() == cloud.color.tobytes()


def test_compact_atlases_round_trip(gl_ctx):
    """A cloud stored with WebP atlases: same quads, exact alpha, close colour, exact normals in
    fewer bytes than lossy planes, one coverage mask for four atlases; a corrupt atlas inside
    the file is a ValueError."""
    from shared.cloud.params import CLOUD_CODECS
    # Unrefined: its atlases are denser, as in a plain image. (Refined layers scatter leaves over
    # larger quads; deflate squeezes the empty texels too and WebP saves less, docs/quality.md.)
    cloud = build_cloud(generate("oak", detail=0.3), ctx=gl_ctx, n_billboards=16, atlas_size=256, refine=False)
    exact, compact = cloud.to_bytes(), cloud.to_bytes(CLOUD_CODECS)
    assert len(compact) * 2 < len(exact)
    back = BillboardCloud.from_bytes(compact)
    np.testing.assert_array_equal(back.corners, cloud.corners)
    for name in ("color", "normal", "prelit", "back", "visibility"):
        a, b = getattr(back, name), getattr(cloud, name)
        np.testing.assert_array_equal(a[..., 3], b[..., 3])
        inside = b[..., 3] > 0
        assert np.abs(a[..., :3].astype(int) - b[..., :3])[inside].mean() < 4.0, name
    np.testing.assert_array_equal(back.normal, cloud.normal)
    planes = cloud.to_bytes({**CLOUD_CODECS, "normal": {"quality": 80, "planes": True}})
    assert len(compact) < len(planes) - 0.3 * len(npzio.loads(planes)["normal.rgb"])
    assert sum(k.endswith(".alpha") for k in npzio.loads(compact).files) == 2  # colour's and the leaf flag
    assert BillboardCloud.from_bytes(exact).color.tobytes() == cloud.color.tobytes()
    with pytest.raises(ValueError, match="codecs name"):
        cloud.to_bytes({"colour": {"quality": 80}})
    import json
    z = dict(npzio.loads(compact))
    z["color.rgb"] = z["color.rgb"][:100]
    with pytest.raises(ValueError, match="corrupt"):
        BillboardCloud.from_bytes(npzio.dumps(z))
    assert json.loads(bytes(z["header"]).decode())["atlases"]["normal"]["codec"] == "webp-lossless"


def trunk_model() -> PlantModel:
    """A bare trunk: a bark cylinder along y, 3 m tall, 0.15 m across."""
    c = trimesh.creation.cylinder(radius=0.075, height=3.0, sections=16)
    c.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))
    return bark_model(c, [0, -1.5, 0])


def test_the_trunk_pair_keeps_the_trunk_from_every_side(gl_ctx):
    model = trunk_model()
    ratios = {}
    for pair_from in (4, 0):
        cloud = build_cloud(model, ctx=gl_ctx, method="hierarchy", n_billboards=4, trunk_pair_from=pair_from,
                            atlas_size=256)
        assert cloud.meta["trunk_pair"] == bool(pair_from)
        seen = []
        for az in np.radians(np.arange(0, 180, 15)):
            cam = Camera(position=(6 * np.cos(az), 0.0, 6 * np.sin(az)), target=(0, 0, 0), fov=35)
            ref = render_model(model, {"v": cam}, (128, 128), ctx=gl_ctx)["v"][..., 3] > 127
            img = draw_cloud(gl_ctx, cloud, cam)[..., 3] > 127
            seen.append(img.sum() / ref.sum())
        ratios[pair_from] = min(seen)
    assert ratios[4] > 0.6, f"the crossed pair shows at least 0.7 of the width from any side: {ratios}"
    assert ratios[0] < 0.4, f"on parallel planes the trunk vanishes edge on: {ratios}"
