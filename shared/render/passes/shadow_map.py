"""The sun's shadow map of the near and middle rings: plants on plants and on the ground.

One orthographic depth map along the sun, fitted to a square around the camera
that covers the ring of ``radius`` metres plus a snap margin. Its centre is
snapped to a grid of whole texels, so the map stays put (and is not drawn again)
while the camera moves inside the margin, and when it does move its texels land
on the old grid (no shimmering edges). Casters are the plants' billboard clouds,
drawn depth-only with the coverage test first (``shadow.vert``/``shadow.frag``);
receivers sample it through ``shaders/shadowmap.glsl`` with a hardware
depth-compare sampler, four bilinear taps (soft edges), fading out toward the
ring's edge where the far tiles' canopy term takes over.
"""
from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from shared.gl.shaders import load_program
from shared.gl.upload import set_uniforms
from shared.render.passes.instances import INSTANCE_LAYOUT, InstanceBuffer

SHADOW_UNIT = 7          # the texture unit receivers sample the map from; no pass binds anything else there
CANOPY_UNIT = 6          # the terrain's leaf-area grid of a far tile (shared/render/canopy.py), likewise
NORMAL_OFFSET_TEXELS = 1.5
# A plant's own crown, this many metres deep toward the sun, does not shadow it: its self-shadowing
# is the baked visibility's (issue 14 item 1), and a crown's cloud in the map is a coarser level
# than the one drawn, which would speckle it. Shadows from one plant onto another survive.
SELF_SHADOW_DEPTH = 1.5
FADE_START = 0.85        # the map's shadow fades out from this fraction of the ring's radius to its edge
SUN_STEP_DEG = 0.5       # the map's sun snaps to this grid of azimuth and elevation: a path's moving sun
                         # redraws it every half degree, not every frame (a 20 m tree's shadow tip moves ~0.2 m)


@dataclass(frozen=True)
class ShadowFit:
    """Where the map lies: a light basis (rows right, up, toward the sun), the snapped centre
    (u, v) in that basis, the square's half side and one texel, all in metres."""

    basis: tuple
    center: tuple
    half: float
    texel: float
    radius: float
    size: int

    @property
    def key(self) -> tuple:
        """Equal keys: the same map (the cache's test)."""
        return self.basis, self.center, self.half, self.size


def light_basis(sun_dir) -> np.ndarray:
    """(3, 3) rows: right, up and the unit vector toward the sun (3,)."""
    s = np.asarray(sun_dir, np.float64)
    if s.shape != (3,) or not np.all(np.isfinite(s)) or np.linalg.norm(s) < 1e-9:
        raise ValueError(f"sun_dir must be a non-zero 3-vector, got {sun_dir!r}")
    s = s / np.linalg.norm(s)
    ref = np.array([1.0, 0.0, 0.0]) if abs(s[1]) > 0.99 else np.array([0.0, 1.0, 0.0])
    right = np.cross(ref, s)
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(s, right), s])


def snap_sun(sun_dir) -> np.ndarray:
    """(3,) the unit sun direction with azimuth and elevation rounded to :data:`SUN_STEP_DEG`."""
    s = light_basis(sun_dir)[2]
    az = np.round(np.degrees(np.arctan2(s[2], s[0])) / SUN_STEP_DEG) * SUN_STEP_DEG
    el = np.round(np.degrees(np.arcsin(np.clip(s[1], -1.0, 1.0))) / SUN_STEP_DEG) * SUN_STEP_DEG
    az, el = np.radians(az), np.radians(el)
    return np.array([np.cos(el) * np.cos(az), np.sin(el), np.cos(el) * np.sin(az)])


def fit_shadow_map(camera_pos, sun_dir, radius: float, size: int, snap_texels: int) -> ShadowFit:
    """The map's square for a ring of ``radius`` metres around ``camera_pos`` (3,).

    The square's half side is radius + one snap step of ``snap_texels`` texels; its centre
    snaps to that step, so a camera that moves less than half a step keeps the same fit;
    the sun snaps to :data:`SUN_STEP_DEG`.
    """
    if not radius > 0:
        raise ValueError(f"shadow radius {radius!r} must be positive")
    if not 0 < 4 * snap_texels < size:
        raise ValueError(f"snap_texels {snap_texels!r} must be positive and under a quarter of the size {size}")
    b = light_basis(snap_sun(sun_dir))
    texel = 2.0 * radius / (size - 2 * snap_texels)
    step = snap_texels * texel
    uv = b[:2] @ np.asarray(camera_pos, np.float64)
    center = tuple(float(c) for c in np.round(uv / step) * step)
    return ShadowFit(tuple(map(tuple, b)), center, radius + step, texel, float(radius), int(size))


def light_matrix(fit: ShadowFit, depth_range: tuple[float, float]) -> np.ndarray:
    """(4, 4) world to clip space of the map; ``depth_range`` (lo, hi) metres along the sun."""
    lo, hi = depth_range
    if not hi > lo:
        raise ValueError(f"depth range {depth_range!r} must be increasing")
    b = np.asarray(fit.basis)
    m = np.eye(4)
    m[0, :3], m[0, 3] = b[0] / fit.half, -fit.center[0] / fit.half
    m[1, :3], m[1, 3] = b[1] / fit.half, -fit.center[1] / fit.half
    # nearest the sun (largest w) -> depth 0
    m[2, :3], m[2, 3] = -2.0 * b[2] / (hi - lo), (hi + lo) / (hi - lo)
    return m


def in_ring(eye, boxes: np.ndarray, radius: float, slack: float = 1.0) -> np.ndarray:
    """Whether each box reaches within the map's ring: eye (3,), boxes (N, 2, 3) -> (N,) bool.

    Measured across the ground (x, z) from the eye, as ``shadow_factor`` in
    shaders/shadowmap.glsl does, with ``slack`` metres to spare; a radius of 0 (no map) meets nothing.
    """
    boxes = np.asarray(boxes, np.float64)
    if boxes.ndim != 3 or boxes.shape[1:] != (2, 3):
        raise ValueError(f"boxes must be (N, 2, 3) low and high corners, got shape {boxes.shape}")
    if np.shape(eye) != (3,):
        raise ValueError(f"eye must be a (3,) point, got shape {np.shape(eye)}")
    if radius <= 0 or len(boxes) == 0:
        return np.zeros(len(boxes), bool)
    e = np.asarray(eye, np.float64)[[0, 2]]
    lo, hi = boxes[:, 0, [0, 2]], boxes[:, 1, [0, 2]]
    gap = np.maximum(np.maximum(lo - e, e - hi), 0.0)
    return np.hypot(gap[:, 0], gap[:, 1]) < radius + slack


def caster_depth_range(fit: ShadowFit, positions: np.ndarray, reach: np.ndarray) -> tuple[float, float]:
    """(lo, hi) along the sun that holds every caster: positions (N, 3), reach (N,) metres around each."""
    if len(positions) == 0:
        return -1.0, 1.0
    w = np.asarray(positions, np.float64) @ np.asarray(fit.basis[2])
    return float((w - reach).min()) - 1.0, float((w + reach).max()) + 1.0


_BIAS = np.array([[0.5, 0, 0, 0.5], [0, 0.5, 0, 0.5], [0, 0, 0.5, 0.5], [0, 0, 0, 1.0]])


class ShadowMap:
    """Owns the depth texture, its framebuffer and the casters' vertex arrays; caches the map.

    ``draw`` renders only when the fit or the casters changed (:attr:`renders` counts them).
    """

    def __init__(self, ctx: moderngl.Context, size: int = 1024, snap_texels: int = 32):
        self.ctx = ctx
        self.size, self.snap_texels = int(size), int(snap_texels)
        self.prog = load_program(ctx, "shadow.vert", "shadow.frag", {"INSTANCED": 1})
        self.depth = ctx.depth_texture((self.size, self.size))
        self.depth.compare_func = "<="
        self.depth.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self.depth.repeat_x = self.depth.repeat_y = False
        self.fbo = ctx.framebuffer(depth_attachment=self.depth)
        self._vaos: dict[int, tuple] = {}   # id(GpuCloud) -> (vao, its instance buffer, the cloud)
        self._key = None
        self._matrix = None
        self.fit: ShadowFit | None = None
        self.renders = 0

    def fit_for(self, camera_pos, sun_dir, radius: float) -> ShadowFit:
        return fit_shadow_map(camera_pos, sun_dir, radius, self.size, self.snap_texels)

    def current(self, fit: ShadowFit, casters_key) -> bool:
        """Whether the cached map already is the one of ``fit`` and these casters."""
        return self._key == (fit.key, casters_key)

    def draw(self, fit: ShadowFit, casters_key, casters) -> tuple[int, int]:
        """Render the map for ``fit`` unless cached; ``casters`` a callable giving
        [(GpuCloud, (N, 7) instance rows)]. Returns (draw calls, triangles) issued."""
        if self.current(fit, casters_key):
            return 0, 0
        groups = [(g, r) for g, r in casters(fit) if len(r)]
        pos = np.concatenate([r[:, :3] for _, r in groups]) if groups else np.zeros((0, 3))
        reach = np.concatenate([r[:, 3] * _cloud_reach(g) for g, r in groups]) if groups else np.zeros(0)
        m_light = light_matrix(fit, caster_depth_range(fit, pos, reach))
        ctx = self.ctx
        prev_fbo, prev_viewport = ctx.fbo, ctx.viewport
        self.fbo.use()
        ctx.viewport = (0, 0, self.size, self.size)
        self.fbo.clear(depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)
        ctx.polygon_offset = 1.5, 2.0  # slope-scaled bias against acne on surfaces facing the sun
        set_uniforms(self.prog, {"m_light": m_light, "texture0": 0, "is_leaf": True})
        calls = tris = 0
        for g, rows in groups:
            vao, inst = self._vao(g)
            n = inst.fill(rows)
            g.textures[0].use(0)
            self.prog["uv_x"].value = 0.5 if g.two_sided else 1.0  # the front's half of a two-sided atlas
            vao.render(moderngl.TRIANGLES, vertices=g.n_indices, instances=n)
            calls += 1
            tris += g.n_indices // 3 * n
        ctx.polygon_offset = 0.0, 0.0
        prev_fbo.use()
        ctx.viewport = prev_viewport
        self._key, self._matrix, self.fit = (fit.key, casters_key), m_light, fit
        self.renders += 1
        return calls, tris

    def uniforms(self) -> dict:
        """What receivers (``shadowmap.glsl``) read; binds the map to :data:`SHADOW_UNIT`."""
        if self.fit is None:
            return {"shadow_on": False}
        self.depth.use(SHADOW_UNIT)
        fit = self.fit
        return {"shadow_on": True, "shadow_map": SHADOW_UNIT, "m_shadow": _BIAS @ self._matrix,
                "shadow_params": (NORMAL_OFFSET_TEXELS * fit.texel, SELF_SHADOW_DEPTH, FADE_START * fit.radius,
                                  fit.radius)}

    def invalidate(self) -> None:
        """Forget the cached map: the next draw renders it (a benchmark's cost of one render)."""
        self._key = None

    def _vao(self, g) -> tuple:
        entry = self._vaos.get(id(g))
        if entry is None or entry[2] is not g:
            vbo, ibo = g.buffers[:2]
            inst = InstanceBuffer(self.ctx)
            vao = self.ctx.vertex_array(self.prog, [(vbo, "3f 12x 2f", "in_position", "in_texcoord_0"),
                                                    (inst.buffer, INSTANCE_LAYOUT, "in_instance", "in_yaw_threshold")],
                                        ibo, skip_errors=True)
            entry = self._vaos[id(g)] = (vao, inst, g)
        return entry[:2]

    def release_casters(self) -> None:
        """Drop the casters' vertex arrays (before their clouds are released)."""
        for vao, inst, _ in self._vaos.values():
            vao.release()
            inst.release()
        self._vaos = {}
        self._key, self.fit = None, None

    def release(self) -> None:
        self.release_casters()
        self.fbo.release()
        self.depth.release()


def _cloud_reach(g) -> float:
    """Metres from a plant's base point to the farthest corner of its cloud, at scale 1."""
    b = g.bounds if g.bounds is not None else np.zeros((2, 3))
    return float(np.linalg.norm(np.abs(b).max(axis=0)))
