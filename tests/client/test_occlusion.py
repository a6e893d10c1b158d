"""Occlusion culling: a tile hidden behind a wall is skipped, a visible one is drawn."""
import numpy as np

from client.occlusion import OcclusionCuller
from shared.gl.target import OffscreenTarget
from shared.render.camera import Camera
from shared.render.lighting import Light
from shared.render.passes.view import view_uniforms


def wall(ctx, cam):
    """Draw an opaque quad filling the view at z = 10 (depth written)."""
    prog = ctx.program(vertex_shader="#version 330\nin vec3 p; uniform mat4 m_proj; uniform mat4 m_view;"
                                     "void main(){gl_Position = m_proj * m_view * vec4(p, 1);}",
                       fragment_shader="#version 330\nout vec4 c; void main(){c = vec4(1);}")
    from shared.gl.upload import set_uniforms
    set_uniforms(prog, {"m_proj": cam.projection(1.0), "m_view": cam.view()})
    quad = np.array([[-50, -50, 10], [50, -50, 10], [50, 50, 10], [-50, -50, 10], [50, 50, 10], [-50, 50, 10]], "f4")
    vbo = ctx.buffer(quad.tobytes())
    vao = ctx.vertex_array(prog, [(vbo, "3f", "p")])
    vao.render()
    vao.release(), vbo.release(), prog.release()


def test_boxes_behind_the_wall_are_hidden_and_in_front_visible(gl_ctx):
    cam = Camera(position=(0.0, 0.0, 0.0), target=(0.0, 0.0, 1.0), fov=60.0, near=0.1, far=500.0)
    culler = OcclusionCuller(gl_ctx)
    behind = np.array([[-2.0, -2.0, 20.0], [2.0, 2.0, 24.0]])
    front = np.array([[-2.0, -2.0, 4.0], [2.0, 2.0, 6.0]])
    beside = np.array([[-2.0, -2.0, 20.0], [2.0, 2.0, 24.0]]) + [200.0, 0.0, 0.0]  # out of the wall's reach? no: out of view
    with OffscreenTarget(gl_ctx, (64, 64), samples=0) as t:
        t.use(clear=(0, 0, 0, 1))
        gl_ctx.enable(__import__("moderngl").DEPTH_TEST)
        wall(gl_ctx, cam)
        culler.begin(view_uniforms(cam, Light(), 1.0))
        qs = {name: culler.box_query(b, np.zeros(3)) for name, b in
              (("behind", behind), ("front", front), ("beside", beside))}
        assert qs["behind"].samples == 0
        assert qs["front"].samples > 0
        assert qs["beside"].samples == 0  # outside the view: no sample either
        # the eye inside a box: never tested, always drawn
        assert culler.box_query(np.array([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]]), np.zeros(3)) is None
        # one frame late for the middle ring: hidden only while the camera stays put
        culler.query_tiles([("behind", behind), ("front", front)], cam.position, cam.forward)
        assert culler.hidden_tiles(cam.position, cam.forward) == {"behind"}
        culler.query_tiles([("behind", behind)], cam.position, cam.forward)
        assert culler.hidden_tiles(cam.position + [5.0, 0, 0], cam.forward) == set(), "moved: draw everything"
    culler.release()


def test_box_queries_write_neither_colour_nor_depth(gl_ctx):
    cam = Camera(position=(0.0, 0.0, 0.0), target=(0.0, 0.0, 1.0), fov=60.0, near=0.1, far=500.0)
    culler = OcclusionCuller(gl_ctx)
    with OffscreenTarget(gl_ctx, (32, 32), samples=0) as t:
        t.use(clear=(0, 0, 0, 1))
        gl_ctx.enable(__import__("moderngl").DEPTH_TEST)
        culler.begin(view_uniforms(cam, Light(), 1.0))
        near_box = np.array([[-3.0, -3.0, 3.0], [3.0, 3.0, 5.0]])
        assert culler.box_query(near_box, np.zeros(3)).samples > 0
        assert t.read()[..., :3].max() == 0, "a box query drew colour"
        far_box = np.array([[-2.0, -2.0, 20.0], [2.0, 2.0, 24.0]])  # behind the first box
        assert culler.box_query(far_box, np.zeros(3)).samples > 0, "a box query wrote depth"
    culler.release()
