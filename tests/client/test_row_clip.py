"""Clip lines from the last frame's depth, in real pixels: what a wall hides is not rasterised, and
the picture stays the same."""
import moderngl
import numpy as np
import pytest

from client.profiler import PassProfiler
from client.renderer import GL_CLIP_DISTANCE0, ForestRenderer, RenderOptions
from client.scene import Frame
from server.bake.cloud_baker import build_cloud
from shared.cloud.params import CHAIN_OVERRIDES
from shared.gl.target import OffscreenTarget
from shared.plant.generator import generate
from shared.render.camera import Camera
from shared.render.lighting import Light
from shared.render.passes.billboards import BillboardPass
from tests.client.test_crossfade import ellipsoid as boulder  # an opaque wall that hides the plants' lower parts

SIZE = (192, 192)
CAM = Camera(position=(0.0, 1.5, 10.0), target=(0.0, 1.5, 0.0), fov=40, near=0.1, far=100)
OPT = dict(terrain=False, far=False, horizon=False, fog_density=0.0, shadows=False, occlusion=False)


@pytest.fixture(scope="module")
def hazel_clouds(gl_ctx):
    m = generate("hazel", detail=0.5)
    # 24 billboards: one line per plant; 12: one per billboard
    return m, [build_cloud(m, ctx=gl_ctx, n_billboards=n, atlas_size=512, **CHAIN_OVERRIDES) for n in (24, 12)]


@pytest.fixture(scope="module")
def renderer(gl_ctx, hazel_clouds):
    m, clouds = hazel_clouds
    r = ForestRenderer(gl_ctx)
    # species 0 the boulder (drawn as geometry), 1 and 2 the hazel with either cloud
    r.set_species([boulder(), m, m], [[clouds[0]], [clouds[0]], [clouds[1]]], clouds[:1] * 3)
    yield r
    r.close()


def frame(species: int, extra_hidden: bool = True) -> Frame:
    wall = np.array([[0.0, -11.9, 5.0, 6.0, 1.0, 0.0, 1.0]], np.float32)    # its top at 2.2 m, 5 m from the eye
    plants = [[0.0, 0.0, -3.0, 1.2, 1.0, 0.0, 0.5], [0.8, 0.0, -5.0, 1.3, 0.6, 0.8, 0.5]]
    if extra_hidden:
        plants.append([0.3, -2.0, -3.0, 0.4, 1.0, 0.0, 0.5])                  # wholly behind the wall
    bb = [[None], [None], [None]]
    bb[species][0] = np.array(plants, np.float32)
    return Frame([wall, None, None], bb)


def draw(gl_ctx, renderer, f, clip, cam=CAM, samples=0, times=2):
    prof = PassProfiler(gl_ctx)
    opt = RenderOptions(clip_hidden=clip, **OPT)
    with OffscreenTarget(gl_ctx, SIZE, samples=samples) as t:
        for _ in range(times):  # the first frame's depth gives the next its lines
            prof.reset()
            t.use(clear=(0, 0, 0, 1))
            st = renderer.draw(f, cam, Light(), 1.0, opt, profiler=prof)
        img = t.read()[..., :3].astype(int)
    prof.release()
    return img, prof.passes["clouds0"].fragments, st


@pytest.mark.parametrize("species,samples", [(1, 0), (2, 0), (1, 4)])
def test_what_the_wall_hides_is_not_rasterised_and_the_picture_is_the_same(gl_ctx, renderer, species, samples):
    f = frame(species)
    whole, frags_whole, st_whole = draw(gl_ctx, renderer, f, clip=False, samples=samples)
    cut, frags_cut, st = draw(gl_ctx, renderer, f, clip=True, samples=samples)
    print(f"species {species}, {samples}x: clouds fragments {frags_whole} -> {frags_cut}; clipped {st.clipped}")
    assert frags_cut < 0.7 * frags_whole, "the plants' parts behind the wall must not be rasterised"
    assert st.clipped["plants"] == 1 and st_whole.clipped["plants"] == 0, "the plant wholly behind is left out"
    changed = (np.abs(cut - whole).max(axis=2) > 8).mean()
    assert changed < (0.002 if samples else 1e-9), f"{changed:.2%} of the pixels changed"
    plant = np.abs(whole - draw(gl_ctx, renderer, Frame([f.geometry[0], None, None], [[None]] * 3), False)[0]).max(2) > 8
    assert plant[:SIZE[1] // 2].sum() > 100, "the plants' tops show above the wall"


def test_lines_that_cut_little_stop_the_readback_for_a_while(gl_ctx, renderer):
    """In the open nothing is hidden: after one frame that cut too little, no depth is read for ``backoff`` frames."""
    f = Frame([None, None, None], [[None], [np.array([[0.0, 0.0, -3.0, 1.0, 1.0, 0.0, 0.5]], np.float32)], [None]])
    rc = renderer.row_clip
    draw(gl_ctx, renderer, f, clip=False, times=1)   # forgets
    draw(gl_ctx, renderer, f, clip=True, times=2)    # the second frame's lines cut nothing: back off
    assert rc.cut_px == 0.0
    for _ in range(rc.backoff):
        draw(gl_ctx, renderer, f, clip=True, times=1)
        assert not rc.active
    draw(gl_ctx, renderer, f, clip=True, times=1)    # read again after the backoff
    draw(gl_ctx, renderer, f, clip=True, times=1)
    assert rc.active


def test_a_camera_that_moved_far_clips_nothing(gl_ctx, renderer):
    f = frame(1, extra_hidden=False)
    draw(gl_ctx, renderer, f, clip=True, times=1)
    moved = Camera(position=(3.0, 1.5, 10.0), target=(3.0, 1.5, 0.0), fov=40, near=0.1, far=100)
    _, frags_moved, st = draw(gl_ctx, renderer, f, clip=True, cam=moved, times=1)
    _, frags_whole, _ = draw(gl_ctx, renderer, f, clip=False, cam=moved, times=1)
    assert frags_moved == frags_whole and st.clipped["plants"] == st.clipped["horizon"] == 0
    # a small move is reprojected: still clipped, still the same picture (forward, so that no
    # new edge of the screen, whose depth the last frame does not know, crosses the plants)
    near = Camera(position=(0.0, 1.55, 9.5), target=(0.0, 1.55, 0.0), fov=40, near=0.1, far=100)
    with OffscreenTarget(gl_ctx, SIZE, samples=0) as t:
        prof = PassProfiler(gl_ctx)
        opt = RenderOptions(clip_hidden=True, **OPT)
        t.use(clear=(0, 0, 0, 1))
        renderer.draw(f, CAM, Light(), 1.0, opt)
        t.use(clear=(0, 0, 0, 1))
        renderer.draw(f, near, Light(), 1.0, opt, profiler=prof)
        img = t.read()[..., :3].astype(int)
        frags_near = prof.passes["clouds0"].fragments
        prof.release()
    whole, frags_near_whole, _ = draw(gl_ctx, renderer, f, clip=False, cam=near, times=1)
    assert frags_near < 0.85 * frags_near_whole
    assert (np.abs(img - whole).max(axis=2) > 8).mean() < 1e-9


def test_a_cloud_drawn_whole_is_cut_card_by_card(gl_ctx, hazel_clouds):
    """The horizon's per-billboard lines: below its line each billboard is gone, above it untouched."""
    _, clouds = hazel_clouds
    bp = BillboardPass(gl_ctx)
    g = bp.upload(clouds[1])
    cam = Camera(position=(0.0, 1.2, 6.0), target=(0.0, 1.2, 0.0), fov=40, near=0.1, far=100)
    n = clouds[1].n_billboards

    def render(lines):
        with OffscreenTarget(gl_ctx, SIZE, samples=0) as t:
            t.use(clear=(0, 0, 0, 0))
            gl_ctx.enable(moderngl.DEPTH_TEST)
            if lines is not None:
                gl_ctx.enable_direct(GL_CLIP_DISTANCE0)
            bp.draw(g, cam, Light(), 1.0, clip_cards=lines)
            gl_ctx.disable_direct(GL_CLIP_DISTANCE0)
            return t.read()[..., 3].astype(int)

    whole, none, half = render(None), render(np.full(n, -2.0)), render(np.zeros(n))
    top, bottom = slice(0, SIZE[1] // 2 - 1), slice(SIZE[1] // 2 + 1, SIZE[1])
    assert np.array_equal(none, whole), "lines below the screen cut nothing"
    assert (whole[bottom] > 0).sum() > 100 and (half[bottom] > 0).sum() == 0, "below the middle, nothing"
    assert np.array_equal(half[top], whole[top]), "above it, everything"
    one = np.full(n, -2.0)
    one[0] = 1.0  # the first billboard wholly cut
    assert 0 < (render(one) > 0).sum() < (whole > 0).sum()
    bp.release_all()


def test_a_target_without_depth_draws_everything_whole(gl_ctx, renderer):
    f = frame(1)
    color = gl_ctx.renderbuffer(SIZE, 4)
    fbo = gl_ctx.framebuffer([color])
    opt = RenderOptions(clip_hidden=True, **OPT)
    try:
        for _ in range(2):
            fbo.use()
            fbo.clear(0, 0, 0, 1)
            st = renderer.draw(f, CAM, Light(), 1.0, opt)
        assert not renderer.row_clip.active and st.clipped["plants"] == st.clipped["horizon"] == 0
    finally:
        renderer.row_clip.forget()
        fbo.release()
        color.release()
