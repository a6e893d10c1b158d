"""Draw billboard clouds, lit from their normal textures, pre-lit, or colour only.

One cloud with a model matrix (the baker's checks, the evaluator, horizon tiles),
or, instanced, every plant of a species that shows its cloud in one call, each
with its own position, scale, yaw and alpha-test threshold (the crossfade).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import moderngl
import numpy as np

from shared.cloud.asset import LIGHTING_MODES, BillboardCloud
from shared.cloud.cards import cloud_cards
from shared.gl.shaders import load_program
from shared.gl.upload import set_uniforms, upload_texture
from shared.render.camera import Camera
from shared.render.lighting import Light
from shared.render.materials import cloud_material_uniforms
from shared.render.hidden_rows import NO_CLIP
from shared.render.slice_cut import across_x
from shared.render.passes.instances import (CARD_CLIPS, CLIPPED_INSTANCE_FLOATS, CLIPPED_INSTANCE_LAYOUT,
                                            CLIPPED_INSTANCE_NAMES, INSTANCE_FLOATS, InstanceBuffer)
from shared.render.passes.shadow_map import snap_sun
from shared.render.passes.view import NO_DEBUG, view_uniforms


@dataclass
class GpuCloud:
    """GL resources of one uploaded cloud, owned by the :class:`BillboardPass`.

    ``vaos``: one vertex array per lighting mode's program, made when first drawn.
    """

    buffers: list                     # vertex buffer, index buffer, each vertex's billboard index; a
                                      # slices' index buffer holds 4 x n_indices (slab_orders: draw one)
    textures: list
    n_indices: int
    materials: dict
    quads: int = 0
    instances: InstanceBuffer | None = None
    vaos: dict = field(default_factory=dict)
    bounds: np.ndarray | None = None  # (2, 3) box of the quads, in the cloud's frame
    hull: np.ndarray | None = None    # (V, 3) the cards' corners, in the cloud's frame (instanced, > 16 billboards)
    card_corners: np.ndarray | None = None  # (N, 4, 3) each billboard's rectangle, in the cloud's frame
    two_sided: bool = False           # texture 0 holds the front's colour | the back's, side by side
    has_visibility: bool = False      # a baked visibility atlas (texture 4)
    lit: moderngl.Texture | None = None   # the lighting atlas (relight passes only; texture 5)
    lit_sun: tuple | None = None          # the snapped sun it was worked out for
    relight_vao: moderngl.VertexArray | None = None  # the slices' whole rectangles, drawn into it
    relight_buffers: list = field(default_factory=list)
    source: object | None = None      # relight passes: the cloud, whose normal and visibility atlases
                                      # each relight uploads for its pass (they stay off the GPU)


def cloud_vertices(cloud: BillboardCloud, tight: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Interleaved (V, 8) float32 position, normal, uv; (T, 3) uint32 triangles; (V,) float32
    billboard index of each vertex.

    ``tight``: each billboard is the convex polygon around its coverage
    (:func:`shared.cloud.cards.cloud_cards`), else its whole rectangle.
    """
    if not tight:
        n = cloud.n_billboards
        nrm = np.repeat(cloud.normals, 4, axis=0)
        tris = (np.array([[0, 1, 2], [0, 2, 3]])[None] + 4 * np.arange(n)[:, None, None]).reshape(-1, 3)
        return (np.hstack([cloud.corners.reshape(-1, 3), nrm, cloud.quad_uvs().reshape(-1, 2)]).astype("f4"),
                tris.astype("u4"), np.repeat(np.arange(n), 4).astype("f4"))
    cards = cloud_cards(cloud)
    return (np.hstack([cards.positions, cards.normals, cards.uvs]).astype("f4"), cards.triangles.astype("u4"),
            cards.card.astype("f4"))


SLAB_SIDES = ((1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0))   # the eye's side of the tile's centre, in x and z


def _slabs_centre(corners) -> np.ndarray:
    """(3,) the centre of the slices' (N, 4, 3) ``corners``, which the orders are made about."""
    c = np.asarray(corners, np.float64).reshape(-1, 3)
    return c.mean(axis=0) if len(c) else np.zeros(3)


def slab_side(eye, corners: np.ndarray) -> int:
    """Which of :data:`SLAB_SIDES` (its index) the ``eye`` (3,) is on, about the centre of the
    slices' (N, 4, 3) ``corners``, the centre :func:`slab_orders` orders them about."""
    c = _slabs_centre(corners)
    return SLAB_SIDES.index((1.0 if eye[0] >= c[0] else -1.0, 1.0 if eye[2] >= c[2] else -1.0))


def slab_orders(corners: np.ndarray, normals: np.ndarray, triangles: np.ndarray, card: np.ndarray) -> np.ndarray:
    """(4, T, 3) the (T, 3) ``triangles`` of slices' billboards, nearest billboard first, for an eye
    on each side (:data:`SLAB_SIDES`) of the centre of their (N, 4, 3) ``corners``.

    A slab whose normal (N, 3) lies along x is nearer the eye on the +x side the larger its x, and
    so for z; ``card`` (V,) is each vertex's billboard. On a CPU rasteriser a slice fragment costs
    its whole shader whenever the depth test lets it through, discarded or not, so a slab drawn
    behind another that is then drawn over it was paid for in full.
    """
    corners = np.asarray(corners, np.float64).reshape(-1, 4, 3)
    normals = np.asarray(normals, np.float64).reshape(-1, 3)
    tris = np.asarray(triangles).reshape(-1, 3)
    if len(corners) != len(normals):
        raise ValueError(f"corners {corners.shape} and normals {normals.shape} must have one row a billboard")
    offset = corners.mean(axis=1) - _slabs_centre(corners)      # (N, 3) each billboard's centre
    along_x = across_x(normals)
    tri_card = np.asarray(card)[tris[:, 0]].astype(np.int64) if len(tris) else np.zeros(0, np.int64)
    out = []
    for sx, sz in SLAB_SIDES:
        key = np.where(along_x, sx * offset[:, 0], sz * offset[:, 2])  # larger: nearer the eye
        rank = np.empty(len(key), np.int64)
        rank[np.argsort(-key, kind="stable")] = np.arange(len(key))
        out.append(tris[np.argsort(rank[tri_card], kind="stable")] if len(tris) else tris)
    return np.stack(out) if out else np.zeros((4, 0, 3), tris.dtype)


def _placeholder(ctx: moderngl.Context) -> moderngl.Texture:
    """A 1 x 1 texture where a program declares a sampler that the cloud does not feed."""
    return upload_texture(ctx, np.zeros((1, 1, 4), np.uint8), repeat=False, mipmaps=False)


def _check_mode(mode: str) -> str:
    if mode not in LIGHTING_MODES:
        raise ValueError(f"lighting mode {mode!r} must be one of {LIGHTING_MODES}")
    return mode


# Horizon slices (server/bake/horizon.py) come in two sets, k slabs across x and k across z,
# each a whole picture of the tile. Drawn both at once, every plant shows twice and a set seen
# edge-on streaks; so each fragment of a slice shows by how squarely its set faces the eye,
# w = a^p / (a^p + b^p) with a, b the |cosines| of the two sets' normals with the horizontal
# view direction: w = 0.9 at 41 degrees off a set's normal, 0.5 at 45, 0.1 at 49. Both sets are
# rasterised only where both show: where its share is under SLICE_CUT_SHARE (35 degrees or more
# off its normal) a slice is cut before it is rasterised (clip distances, billboard.vert). Against
# p = 4 (w = 0.9 at 30 degrees, so a cut only within 14 degrees of edge-on), the horizon pass
# rasterised 13 to 39 % fewer fragments and took 7 to 34 % less CPU on bench/frame_budget.py's
# cameras, SSIM against the geometry +0.002 to +0.004 (docs/results.md).
SLICE_SET_POWER = 16
SLICE_CUT_SHARE = 1.0 / 256.0
GL_CLIP_DISTANCE1, GL_CLIP_DISTANCE2 = 0x3001, 0x3002


def slice_cut_ratio(power: float = SLICE_SET_POWER, share: float = SLICE_CUT_SHARE) -> float:
    """r such that a set's share a^p / (a^p + b^p) is under ``share`` exactly where a < r b."""
    if not 0.0 < share < 0.5:
        raise ValueError(f"slice cut share {share!r} must lie in (0, 0.5)")
    return (share / (1.0 - share)) ** (1.0 / power)


# The slices' lighting atlas (BillboardPass.relight) has this many times fewer texels a side than
# their normal atlas, each the mean of the lighting of those it covers.
LIGHTING_SHRINK = 2
# A cloud drawn whole gets a clip line for each of its first this many billboards (a uniform
# array; horizon tiles have 12); the rest are never clipped.
MAX_CLIPPED_CARDS = 64


class BillboardPass:
    """Owns the GL resources of the clouds it uploads.

    ``slice_sets``: the clouds are horizon slices in two sets (x and z slabs), crossfaded by
    the view direction per fragment (:data:`SLICE_SET_POWER`).

    ``relight``: normal-mapped clouds drawn without rotation (the horizon's slices) may carry a
    lighting atlas, worked out by :meth:`relight` once for a sun (snapped as the shadow map's
    is) instead of per fragment: on llvmpipe the per-fragment lighting was two thirds of the
    horizon pass (140 of 1024 x 768's mixed-300 horizon CPU ms were 49 with none). A cloud gets
    its atlas as it is uploaded, for the sun last drawn, and is drawn from it, one made for an
    earlier sun until :meth:`relight` catches up (the renderer does, nearest first, a few a
    frame). Its normal and visibility atlases stay on the CPU (the tile's payload); each relight
    uploads their level 0 for the pass only. Kept on the GPU beside the atlas they held 2.7 MB
    a horizon tile (on llvmpipe, process memory) more.
    """

    def __init__(self, ctx: moderngl.Context, instanced: bool = False, tight: bool = True,
                 slice_sets: bool = False, relight: bool = False):
        if relight and instanced:
            raise ValueError("relight needs clouds drawn without rotation; an instanced pass yaws each plant")
        self.ctx = ctx
        self.instanced = bool(instanced)
        self.tight = bool(tight)
        self.slice_sets = bool(slice_sets)
        self.relights = bool(relight)
        # The lighting mode is a #define: one program per mode, no per-fragment branch on a uniform.
        base = {"INSTANCED": 1} if instanced else {"MAX_CLIPPED_CARDS": MAX_CLIPPED_CARDS}
        if slice_sets:
            base["SLICE_SETS"] = SLICE_SET_POWER
            base["SLICE_CUT"] = f"{slice_cut_ratio():.6f}"
            # horizon slices lie beyond the sun's shadow map and are drawn without it: its lookups
            # compiled out (llvmpipe paid for them with the map off: 20 % of the pass)
            base["SHADOW_MAP"] = 0
        self.programs = {m: load_program(ctx, "billboard.vert", "billboard.frag", {**base, "LIGHTING": i})
                         for i, m in enumerate(LIGHTING_MODES)}
        if relight:
            self.programs["relit"] = load_program(ctx, "billboard.vert", "billboard.frag",
                                                  {**base, "LIGHTING": 0, "RELIT": 1})
            self.relight_prog = load_program(ctx, "relight.vert", "relight.frag")
        self.prog = self.programs["normal"]
        self._uploaded: list[GpuCloud] = []
        self.relit_count = 0   # lighting atlases worked out so far (tests, profiling)
        self._sun_memo = (None, None)
        self._last_light: Light | None = None   # what an uploaded cloud's first lighting atlas is made for

    def upload(self, cloud: BillboardCloud) -> GpuCloud:
        """Quads and the atlases (colour, normal, pre-lit, back, visibility) of ``cloud``."""
        verts, tris, card = cloud_vertices(cloud, self.tight)
        vbo = self.ctx.buffer(verts.tobytes())
        # slices: the triangles in four orders, nearest slab first for each side the eye may be on
        ibo = self.ctx.buffer((slab_orders(cloud.corners, cloud.normals, tris, card) if self.slice_sets
                               else tris).astype("u4").tobytes())
        # clouds are clipped card by card (shared.render.hidden_rows): each vertex knows its billboard
        buffers = [vbo, ibo, self.ctx.buffer(card.tobytes())]
        inst = InstanceBuffer(self.ctx, floats=CLIPPED_INSTANCE_FLOATS) if self.instanced else None
        # a relit cloud is lit from its lighting atlas from the start: its normal and visibility
        # atlases only pass through the GPU to make it (relight)
        relit = self.relights and cloud.n_billboards > 0
        # The colour seen from behind in the right half of the colour atlas, beside the front's
        # (both share one coverage mask), so that one fetch gives a fragment its side's colour
        # and its coverage (billboard.frag). llvmpipe runs both sides of a branch, so a back
        # colour atlas of its own was fetched for every fragment, whether it looked at a back or
        # the cloud had none: 3 to 8 of the horizon pass's 34 to 46 ms of CPU at 640 x 480
        # (mixed-300), 10 to 18 % of the clouds' on forest-1000.
        packed = cloud.two_sided
        color = np.hstack([cloud.color, cloud.back]) if packed else cloud.color
        # alpha_max 254: the dithered coverage never reaches 255, so threshold 1.0 shows nothing
        texs = [upload_texture(self.ctx, color, repeat=False, alpha_cutoff=0.5, alpha_max=254, srgb=True),
                _placeholder(self.ctx) if relit else upload_texture(self.ctx, cloud.normal, repeat=False),
                upload_texture(self.ctx, cloud.prelit, repeat=False, alpha_cutoff=0.5, alpha_max=254),
                _placeholder(self.ctx),  # unit 3: the back's colour is in texture 0's right half
                # what each texel sees of the sky and the sun; 1x1 when the cloud has none
                _placeholder(self.ctx) if relit else
                upload_texture(self.ctx, cloud.visibility, repeat=False, mipmaps=cloud.has_visibility,
                               anisotropy=1.0)]
        if cloud.has_visibility and not relit:  # smooth across texels: the nearest mip level, not two (4 ns, not 13)
            texs[-1].filter = (moderngl.LINEAR_MIPMAP_NEAREST, moderngl.LINEAR)
        c = cloud.corners.reshape(-1, 3)
        box = np.stack([c.min(0), c.max(0)]).astype(np.float64) if len(c) else np.zeros((2, 3))
        gpu = GpuCloud(buffers, texs, tris.size, cloud.meta.get("materials", {}), cloud.n_billboards, inst,
                       bounds=box, two_sided=cloud.two_sided, has_visibility=cloud.has_visibility,
                       # a plant's clip line needs its nearest point: one of these, where its billboards
                       # are too many to have a line each (client/row_clip.py)
                       hull=np.unique(verts[:, :3].astype(np.float64), axis=0)
                       if self.instanced and cloud.n_billboards > CARD_CLIPS else None,
                       card_corners=cloud.corners.astype(np.float64))
        if relit:
            # whole rectangles, not the tight cards: the atlas's mip levels average texels outside a card
            rv, rt, _ = cloud_vertices(cloud, tight=False)
            rvbo, ribo = self.ctx.buffer(rv.tobytes()), self.ctx.buffer(rt.tobytes())
            gpu.relight_buffers = [rvbo, ribo]
            gpu.source = cloud
            gpu.relight_vao = self.ctx.vertex_array(self.relight_prog, [(rvbo, "12x 3f 2f", "in_normal", "in_texcoord_0")],
                                                    ribo, skip_errors=True)
            # for the sun last drawn (the renderer relights it, nearest first, if that one moves)
            self.relight(gpu, self._last_light or Light())
        self._uploaded.append(gpu)
        return gpu

    def relight(self, gpu: GpuCloud, light: Light) -> bool:
        """Work out ``gpu``'s lighting atlas for ``light``'s sun unless it has it; True if it did.

        One fragment a texel over every slice's rectangle (``relight.frag``), from level 0 of the
        cloud's normal and visibility atlases uploaded for the pass, then mip levels.
        """
        if not self.relights:
            raise ValueError("this BillboardPass was made without relight=True")
        sun = self._sun_key(light)
        if gpu.relight_vao is None or gpu.lit_sun == sun:
            return False
        ctx = self.ctx
        self._last_light = light
        # level 0 of the normal and visibility atlases, on the GPU for this pass only
        temporary = [upload_texture(ctx, gpu.source.normal, repeat=False, mipmaps=False),
                     upload_texture(ctx, gpu.source.visibility, repeat=False, mipmaps=False)]
        normal, visibility = temporary
        w, h = (max(1, n // LIGHTING_SHRINK) for n in normal.size)
        if gpu.lit is None:  # the front's lighting in the left half, the back's in the right
            gpu.lit = ctx.texture((2 * w, h), 4)
            gpu.lit.repeat_x = gpu.lit.repeat_y = False
        fbo = ctx.framebuffer(color_attachments=[gpu.lit])
        prev_fbo, prev_viewport = ctx.fbo, ctx.viewport
        try:
            fbo.use()
            fbo.clear(1.0, 0.75, 0.0, 0.0)  # outside the rectangles: the sky, no sun
            ctx.disable(moderngl.DEPTH_TEST)
            normal.use(1)
            visibility.use(4)
            for i, side in enumerate((1.0, -1.0)):
                ctx.viewport = (i * w, 0, w, h)
                set_uniforms(self.relight_prog, {"texture1": 1, "texture4": 4, "has_visibility": gpu.has_visibility,
                                                 "sun_obj": sun, "side": side})
                gpu.relight_vao.render(moderngl.TRIANGLES)
        finally:
            if not isinstance(prev_fbo.mglo, moderngl.InvalidObject):  # a target released since it was bound
                prev_fbo.use()
                ctx.viewport = prev_viewport
            ctx.enable(moderngl.DEPTH_TEST)  # as every pass leaves it
            fbo.release()
            for t in temporary:
                t.release()
        gpu.lit.build_mipmaps()
        gpu.lit.filter = (moderngl.LINEAR_MIPMAP_NEAREST, moderngl.LINEAR)  # smooth across texels, one level (4 ns)
        gpu.lit_sun = sun
        self.relit_count += 1
        return True

    def is_relit(self, gpu: GpuCloud, light: Light) -> bool:
        """Whether ``gpu``'s lighting atlas was made for ``light``'s (snapped) sun."""
        return gpu.lit_sun is not None and gpu.lit_sun == self._sun_key(light)

    def _sun_key(self, light: Light) -> tuple:
        """The snapped sun of ``light``, kept for the last sun asked (asked once a tile a frame)."""
        raw = tuple(float(v) for v in light.sun_dir)
        if self._sun_memo[0] != raw:
            self._sun_memo = (raw, tuple(float(v) for v in snap_sun(raw)))
        return self._sun_memo[1]

    def draw(self, gpu: GpuCloud, camera: Camera, light: Light, aspect: float,
             model_matrix: np.ndarray | None = None, alpha_cutoff: float = 0.5, mode: str = "normal",
             fog: tuple | None = None, debug_color=NO_DEBUG, slice_cut=None,
             clip_cards=None) -> int:
        """Draw one cloud. ``fog`` is (colour, density per metre); returns the draw calls issued.

        ``clip_cards``: (N,) NDC y below which each billboard is cut off, while GL_CLIP_DISTANCE0
        is enabled (:mod:`shared.render.hidden_rows`); the first :data:`MAX_CLIPPED_CARDS` only.

        ``slice_cut`` (a :class:`shared.render.slice_cut.SliceCut`), slice sets only: each fragment
        shows by its share of the cut (the tile's plants by the rest).
        """
        if self.instanced:
            raise ValueError("an instanced BillboardPass draws with draw_instances()")
        if slice_cut is not None and not self.slice_sets:
            raise ValueError(f"slice_cut {slice_cut!r} needs a BillboardPass made with slice_sets=True")
        m = np.eye(4) if model_matrix is None else np.asarray(model_matrix, np.float64)
        rot = m[:3, :3] / np.cbrt(abs(np.linalg.det(m[:3, :3])) or 1.0)
        cut = {"slice_ramp": (0.0, 0.0, 0.0), "slice_old": (0.0, 0.0, 0.0), "slice_new": (0.0, 0.0, 0.0, 1.0)}
        if slice_cut is not None:
            cut = {"slice_ramp": (slice_cut.start, slice_cut.width, 1.0), "slice_old": slice_cut.old,
                   "slice_new": (*slice_cut.new, slice_cut.t)}
        if self.relights:
            self._last_light = light
        if mode == "normal" and gpu.lit is not None:
            # the atlas holds the light in the cloud's own frame
            if not np.allclose(rot, np.eye(3), atol=1e-6):
                raise ValueError("a relit cloud is drawn without rotation (its lighting atlas is in its own frame)")
            mode = "relit"
        prog = self._begin(gpu, mode, {**view_uniforms(camera, light, aspect, fog, debug_color, m),
                                        "alpha_cutoff": float(alpha_cutoff), **cut})
        if "clip_cards" in prog:
            lines = np.full(MAX_CLIPPED_CARDS, NO_CLIP, np.float32)
            if clip_cards is not None:
                c = np.asarray(clip_cards, np.float32).ravel()[:MAX_CLIPPED_CARDS]
                lines[:len(c)] = c
            prog["clip_cards"].write(lines.tobytes())
        if "m_model_normal" in prog:
            prog["m_model_normal"].write(np.ascontiguousarray(rot.T, dtype="f4").tobytes())
        if self.slice_sets:  # slices are cut where their set's share is nil (billboard.vert)
            self.ctx.enable_direct(GL_CLIP_DISTANCE1)
            self.ctx.enable_direct(GL_CLIP_DISTANCE2)
        try:
            first = 0
            if self.slice_sets and gpu.card_corners is not None and len(gpu.card_corners):
                eye = np.linalg.solve(m, np.append(np.asarray(camera.position, np.float64), 1.0))[:3]  # in the cloud's frame
                first = slab_side(eye, gpu.card_corners) * gpu.n_indices
            self._vao(gpu, mode).render(moderngl.TRIANGLES, vertices=gpu.n_indices, first=first)
        finally:
            if self.slice_sets:
                self.ctx.disable_direct(GL_CLIP_DISTANCE1)
                self.ctx.disable_direct(GL_CLIP_DISTANCE2)
        return 1

    def draw_instances(self, gpu: GpuCloud, instances: np.ndarray, frame_uniforms: dict, mode: str = "normal",
                       debug_color=NO_DEBUG, band_color=(0.0, 0.0, 0.0)) -> int:
        """Draw ``instances`` (N, 7) rows (x, y, z, scale, cos yaw, sin yaw, alpha threshold) of one
        cloud, or (N, 24) with each plant's clip line and its first 16 billboards' (NDC y,
        :mod:`shared.render.hidden_rows`; the billboards' are used when the cloud has at most 16)."""
        if gpu.instances is None:
            raise ValueError("this cloud was uploaded by a BillboardPass without instancing")
        instances = np.asarray(instances, np.float32)
        if instances.ndim == 2 and instances.shape[1] == INSTANCE_FLOATS:
            instances = np.hstack([instances, np.full((len(instances), 1 + CARD_CLIPS), NO_CLIP, np.float32)])
        n = gpu.instances.fill(instances)
        if n == 0:
            return 0
        self._begin(gpu, mode, {**frame_uniforms, "alpha_cutoff": 0.5, "card_clips": gpu.quads <= CARD_CLIPS,
                                "debug_color": tuple(debug_color), "debug_band_color": tuple(band_color)})
        self._vao(gpu, mode).render(moderngl.TRIANGLES, vertices=gpu.n_indices, instances=n)
        return 1

    def _vao(self, gpu: GpuCloud, mode: str) -> moderngl.VertexArray:
        vao = gpu.vaos.get(mode)
        if vao is None:
            vbo, ibo, card = gpu.buffers
            bindings = [(vbo, "3f 3f 2f", "in_position", "in_normal", "in_texcoord_0"), (card, "1f", "in_card")]
            if gpu.instances is not None:
                bindings.append((gpu.instances.buffer, CLIPPED_INSTANCE_LAYOUT, *CLIPPED_INSTANCE_NAMES))
            vao = gpu.vaos[mode] = self.ctx.vertex_array(self.programs[mode], bindings, ibo, skip_errors=True)
        return vao

    def _begin(self, gpu: GpuCloud, mode: str, uniforms: dict) -> moderngl.Program:
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        for i, t in enumerate(gpu.textures):
            t.use(i)
        if mode == "relit":
            gpu.lit.use(5)
        prog = self.programs["relit" if mode == "relit" else _check_mode(mode)]
        set_uniforms(prog, {**uniforms, **cloud_material_uniforms(gpu.materials),
                            "texture0": 0, "texture1": 1, "texture2": 2, "texture4": 4,
                            "texture5": 5, "has_back": gpu.two_sided, "has_visibility": gpu.has_visibility})
        return prog

    def release(self, gpu: GpuCloud) -> None:
        """Release one uploaded cloud's GL objects."""
        for vao in gpu.vaos.values():
            vao.release()
        gpu.vaos = {}
        extra = [o for o in (gpu.lit, gpu.relight_vao) if o is not None] + gpu.relight_buffers
        for obj in gpu.buffers + gpu.textures + extra:
            obj.release()
        gpu.lit = gpu.relight_vao = gpu.lit_sun = gpu.source = None
        gpu.relight_buffers = []
        if gpu.instances is not None:
            gpu.instances.release()
        if gpu in self._uploaded:
            self._uploaded.remove(gpu)

    def release_all(self) -> None:
        """Release everything this pass uploaded."""
        for gpu in list(self._uploaded):
            self.release(gpu)
