"""The client's renderer: draws a :class:`client.scene.Frame` through the shared passes.

It owns the passes, and so every GL object drawn (the scene holds none). Per
frame, front to back so the depth test rejects hidden fragments before they are
shaded: per species one instanced geometry draw per material (near ring and
band, per-instance keep fraction that drops leaves in their crossfade order),
one instanced billboard draw of the full and one of the coarse cloud (band and
middle ring, per-instance alpha threshold), merged far tiles (one draw each),
horizon tiles (one draw each), terrain tiles, and the sky last. So the draw
calls are about far + horizon + terrain tiles + 4 x species + 1.
"""
from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field

import moderngl
import numpy as np

from shared.cloud.asset import LIGHTING_MODES, BillboardCloud
from shared.gl.shaders import load_program, release_programs
from shared.gl.upload import set_uniforms
from shared.plant.model import PlantModel
from shared.render.camera import Camera
from shared.render.canopy import card_fill, cloud_canopy, far_tile_canopy
from shared.render.lighting import Light
from shared.render.passes.billboards import BillboardPass, GpuCloud
from shared.render.passes.far_tiles import FarTilePass
from shared.render.passes.geometry import GeometryPass, GpuPlant
from shared.render.passes.instances import INSTANCE_FLOATS
from shared.render.passes.shadow_map import ShadowMap, in_ring
from shared.render.passes.surfaces import SurfacePass
from shared.render.passes.terrain import TerrainPass
from shared.render.passes.view import NO_DEBUG, view_uniforms

from .row_clip import RowClipper
from .profiler import NoProfiler

GL_CLIP_DISTANCE0 = 0x3000


@contextmanager
def clip_distance(ctx: moderngl.Context, lines):
    """GL_CLIP_DISTANCE0 on while drawing, when some of ``lines`` (clip lines, NDC y) cut anything:
    llvmpipe clips every triangle of a draw with it on, so a draw with none leaves it off."""
    on = lines is not None and bool(np.any(np.asarray(lines) > -1.0))   # below the screen's bottom: nothing
    if on:
        ctx.enable_direct(GL_CLIP_DISTANCE0)
    try:
        yield
    finally:
        if on:
            ctx.disable_direct(GL_CLIP_DISTANCE0)

DEBUG_COLORS = {  # LOD debug view: near red, band orange, middle green, far blue, horizon violet
    "near": (0.9, 0.15, 0.1), "band": (1.0, 0.6, 0.0), "middle": (0.2, 0.8, 0.2),
    "far": (0.15, 0.35, 0.95), "horizon": (0.6, 0.2, 0.8), "terrain": (0.45, 0.42, 0.38),
    "surface": (0.1, 0.75, 0.85)}


@dataclass
class RenderOptions:
    """What to draw and how: LOD classes on or off, lighting mode, LOD colours, fog and sky."""

    near: bool = True
    band: bool = True
    middle: bool = True
    far: bool = True
    horizon: bool = True
    surfaces: bool = False        # canopy surfaces for tiles seen from above (shared/render/surface.py;
                                  # opt-in: across the canopy they read as foil, docs/results.md)
    terrain: bool = True
    lighting: str = "normal"      # normal | prelit | color
    debug_lod: bool = False
    occlusion: bool = True        # skip far and middle-ring tiles the last frame's depth hides (client/row_clip.py)
    # cut off the part of each cloud plant and horizon tile below the rows the last frame's depth
    # hides there (client/row_clip.py): seen across a canopy, every crown's lower part
    clip_hidden: bool = True
    shadows: bool = True          # the sun's shadow map over the near and middle rings
    # Horizon tiles whose lighting atlas (BillboardPass.relight) is worked out again per frame at
    # most when the sun moves, nearest first, about 4 ms each; the others are drawn from their
    # atlas of the sun before meanwhile (each tile gets its first as it is uploaded).
    relight_per_frame: int = 2
    fog_density: float = 0.0012
    fog_color: tuple = (0.72, 0.79, 0.86)
    zenith_color: tuple = (0.36, 0.52, 0.74)


@dataclass
class FrameStats:
    """Counts of one drawn frame: draw calls, triangles, plants per class, tiles per kind."""

    draw_calls: int = 0
    triangles: int = 0
    plants: dict = field(default_factory=lambda: {"near": 0, "band": 0, "middle": 0})
    tiles: dict = field(default_factory=lambda: {"far": 0, "horizon": 0, "surface": 0, "terrain": 0})
    # cloud plants, horizon, far, middle-ring and terrain tiles left out as wholly hidden by the last
    # frame's depth (client/row_clip.py)
    clipped: dict = field(default_factory=lambda: {"plants": 0, "horizon": 0, "far": 0, "middle": 0, "terrain": 0})


class _Counter:
    """Adds a pass's draw calls and triangles to the frame's stats and to its profiled cost."""

    def __init__(self, stats: FrameStats, cost):
        self.stats, self.cost = stats, cost

    def add(self, calls: int, triangles: int) -> None:
        self.stats.draw_calls += calls
        self.stats.triangles += triangles
        self.cost.draw_calls += calls
        self.cost.triangles += triangles


class _Species:
    """GPU resources of one species: its instanced geometry and its cloud LOD chain, finest first."""

    def __init__(self, geometry: GpuPlant, chain: list[GpuCloud]):
        self.geometry, self.chain = geometry, chain


class ForestRenderer:
    """Draws frames of the streamed forest; owns and releases every GPU object it uses."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.geometry_pass = GeometryPass(ctx, instanced=True)
        self.cloud_pass = BillboardPass(ctx, instanced=True)
        self.horizon_pass = BillboardPass(ctx, slice_sets=True, relight=True)
        self.terrain_pass = TerrainPass(ctx)
        self.surface_pass = SurfacePass(ctx)
        self.far_pass: FarTilePass | None = None
        self.surface_source: FarTilePass | None = None   # the species clouds canopy surfaces bake from
        self.row_clip = RowClipper(ctx)
        self._depth_key = None   # the camera this frame's depth cells were made for
        self.shadow_map = ShadowMap(ctx)
        self.sky_prog = load_program(ctx, "sky.vert", "sky.frag")
        self.sky_vao = ctx.vertex_array(self.sky_prog, [])
        self.species: list[_Species] = []
        self.far: dict = {}
        self.horizon: dict = {}
        self.terrain: dict = {}
        self.surfaces: dict = {}   # TileRef (instances or far) -> GpuSurface, None for a tile with nothing to show
        self.canopy: dict = {}     # (kind, (level, x, z)) -> GpuCanopy of a far or horizon tile's ground
        self._fills: list[float] = []

    # ---- resources -------------------------------------------------------------------
    def set_species(self, models: list[PlantModel], chains: list[list[BillboardCloud]],
                    coarse: list[BillboardCloud], surface: list[BillboardCloud] | None = None):
        """Upload the world's species: a model and a cloud LOD chain (finest first) each, the
        coarse clouds far tiles are merged from and the clouds canopy surfaces are baked from
        (default: the coarse ones); replaces earlier species."""
        if len({len(c) for c in chains}) > 1:
            raise ValueError(f"every species needs a chain of the same length, got {[len(c) for c in chains]}")
        self._release_species()
        self.shadow_map.release_casters()
        self.species = [_Species(self.geometry_pass.upload(m), [self.cloud_pass.upload(c) for c in chain])
                        for m, chain in zip(models, chains)]
        if self.far_pass is not None:
            self.far_pass.release_all()
        for kind, key in [k for k in self.canopy if k[0] == "far"]:
            self._drop_canopy(kind, key)
        self._release_surfaces()
        self.far = {}
        self.far_pass = FarTilePass(self.ctx, coarse)
        if self.surface_source is not None:
            self.surface_source.release_all()
        self.surface_source = FarTilePass(self.ctx, surface) if surface is not None else None
        self._fills = [card_fill(c) for c in coarse]

    def _release_species(self) -> None:
        for s in self.species:
            self.geometry_pass.release(s.geometry)
            for g in s.chain:
                self.cloud_pass.release(g)
        self.species = []

    def _release_surfaces(self) -> None:
        self.surface_pass.release_all()
        self.surfaces = {}

    def has_surface(self, ref) -> bool:
        """Whether tile ``ref``'s canopy surface was baked (an empty one counts)."""
        return ref in self.surfaces

    def bake_surface(self, ref, tile, texels: int) -> None:
        """Bake the canopy surface of tile ``ref`` from its plants merged as a far tile (``tile``)."""
        old = self.surfaces.pop(ref, None)
        if old is not None:
            self.surface_pass.release(old)
        src = self.surface_source if self.surface_source is not None and tile.layers == self.surface_source.layers \
            else self.far_pass
        self.surfaces[ref] = self.surface_pass.bake(src, tile, texels)

    def surface_boxes(self) -> dict:
        """{TileRef: ((2, 3) box, crown top y)} of the surfaces that have something to draw (the scene's choice)."""
        return {r: (g.bounds, g.top) for r, g in self.surfaces.items() if g is not None}

    def has(self, kind: str, key) -> bool:
        """Whether tile ``key`` of ``kind`` (far, horizon or terrain) is on the GPU."""
        return key in {"far": self.far, "horizon": self.horizon, "terrain": self.terrain}[kind]

    def upload(self, kind: str, key, payload, canopy=None) -> int:
        """Upload one tile's payload; returns its GPU bytes (for the upload budget).

        far: a FarTile; horizon: a BillboardCloud; terrain: (world, level, x, z). ``canopy``: the
        tile's leaf-area grid when the caller computed it off this thread (else computed here).
        """
        # Empty tiles (clearings) are remembered as None: on hand, nothing to draw.
        if kind == "far":
            self.far[key] = self.far_pass.upload(payload) if len(payload.indices) else None
            if len(payload.indices):
                self._set_canopy(kind, key, canopy or far_tile_canopy(payload, self._fills))
            return payload.nbytes
        if kind == "horizon":
            self.horizon[key] = self.horizon_pass.upload(payload) if payload.n_billboards else None
            if payload.n_billboards:
                self._set_canopy(kind, key, canopy or cloud_canopy(payload))
            return payload.color.nbytes + payload.normal.nbytes
        if kind == "terrain":
            gpu = self.terrain_pass.upload(*payload)
            self.terrain[key] = gpu
            return gpu.nbytes
        raise ValueError(f"unknown tile kind {kind!r}")

    def _set_canopy(self, kind: str, key, canopy) -> None:
        self._drop_canopy(kind, key)
        self.canopy[(kind, key.key)] = self.terrain_pass.upload_canopy(*canopy)

    def _drop_canopy(self, kind: str, key) -> None:
        old = self.canopy.pop((kind, getattr(key, "key", key)), None)
        if old is not None:
            self.terrain_pass.release_canopy(old)

    def release(self, kind: str, key) -> None:
        """Release one tile's GPU objects (nothing when it is not on the GPU)."""
        if kind in ("far", "horizon"):
            self._drop_canopy(kind, key)
        surface = self.surfaces.pop(key, None)
        if surface is not None:
            self.surface_pass.release(surface)
        passes = {"far": self.far_pass, "horizon": self.horizon_pass, "terrain": self.terrain_pass}
        tiles = {"far": self.far, "horizon": self.horizon, "terrain": self.terrain}.get(kind)
        if tiles is not None and key in tiles:
            gpu = tiles.pop(key)
            if gpu is not None:
                passes[kind].release(gpu)

    # ---- frame -------------------------------------------------------------------------
    def draw(self, frame, camera: Camera, light: Light, aspect: float, opt: RenderOptions,
             profiler=None) -> FrameStats:
        """Draw ``frame`` (a :class:`client.scene.Frame`) into the bound framebuffer.

        ``profiler`` (a :class:`client.profiler.PassProfiler`) measures each pass.
        """
        ctx = self.ctx
        prof = profiler or NoProfiler()
        st = FrameStats()
        fog = (opt.fog_color, opt.fog_density)
        common = view_uniforms(camera, light, aspect, fog)
        dbg = (lambda k: (*DEBUG_COLORS[k], 0.85)) if opt.debug_lod else (lambda k: NO_DEBUG)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<="
        ctx.disable(moderngl.CULL_FACE)
        mode = opt.lighting if opt.lighting in LIGHTING_MODES else "normal"
        self._begin_depth(camera, aspect, opt)
        st.clipped["middle"] = frame.occluded
        clip = opt.clip_hidden and self.row_clip.active
        with prof.section("shadow") as cost:
            common.update(self._shadows(frame, camera, light, opt, _Counter(st, cost)))
        with prof.section("geometry") as cost:
            self._draw_geometry(frame, common, opt, dbg, _Counter(st, cost))
        for level in range(len(self.species[0].chain) if self.species else 0):
            with prof.section(f"clouds{level}") as cost:
                self._draw_billboards([rows[level] if level < len(rows) else None for rows in frame.billboards],
                                      [s.chain[level] for s in self.species], common, opt, mode, dbg,
                                      _Counter(st, cost))
        with prof.section("surfaces") as cost:
            count = _Counter(st, cost)
            if opt.surfaces and frame.surfaces and self.far_pass is not None:
                self.surface_pass.follow_sun(light.sun_dir)
                self.surface_pass.begin({**common, "debug_color": dbg("surface"), "surface_ramp": frame.surface_ramp},
                                        self.far_pass.materials, "color" if mode != "normal" else mode)
                for ref, share in frame.surfaces:
                    g = self.surfaces.get(ref)
                    if g is not None:
                        count.add(self.surface_pass.draw(g, share, camera.position), g.n_indices // 3)
                        st.tiles["surface"] += 1
        with prof.section("far") as cost:
            count = _Counter(st, cost)
            if opt.far and self.far_pass is not None and frame.far:
                self.far_pass.begin(camera, light, aspect, mode=mode, fog=fog, debug_color=dbg("far"))
                drawn = [(threshold, g) for key, threshold in frame.far if (g := self.far.get(key)) is not None]
                hidden = (self.row_clip.boxes(*np.array([g.bounds for _, g in drawn]).transpose(1, 0, 2))
                          if opt.occlusion and drawn else np.zeros(len(drawn), bool))
                st.clipped["far"] += int(hidden.sum())
                for (threshold, g), h in zip(drawn, hidden):
                    if not h:
                        count.add(self.far_pass.draw(g, threshold), g.n_indices // 3)
                        st.tiles["far"] += 1
        with prof.section("relight"):
            if opt.horizon and mode == "normal":
                todo = self.stale_lighting(frame, light, opt.relight_per_frame)
                for g in todo:
                    self.horizon_pass.relight(g, light)
        with prof.section("horizon") as cost:
            count = _Counter(st, cost)
            if opt.horizon:
                drawn = [(key, threshold, g) for key, threshold in frame.horizon
                         if (g := self.horizon.get(key)) is not None]
                clips, hidden = (self.row_clip.tiles([g for _, _, g in drawn]) if clip
                                 else ([None] * len(drawn), np.zeros(len(drawn), bool)))
                st.clipped["horizon"] += int(hidden.sum())
                for (key, threshold, g), lines, h in zip(drawn, clips, hidden):
                    if not h:
                        with clip_distance(ctx, lines):
                            count.add(self.horizon_pass.draw(g, camera, light, aspect, alpha_cutoff=threshold,
                                                             mode="color" if mode == "prelit" else mode,
                                                             fog=fog, debug_color=dbg("horizon"),
                                                             slice_cut=frame.slice_cut if key in frame.sliced else None,
                                                             clip_cards=lines),
                                      g.n_indices // 3)
                        st.tiles["horizon"] += 1
        with prof.section("terrain") as cost:
            count = _Counter(st, cost)
            if opt.terrain:
                self.terrain_pass.begin({**common, "debug_color": dbg("terrain")})
                canopy = opt.shadows and not opt.debug_lod
                drawn = [(key, g) for key in frame.terrain if (g := self.terrain.get(key)) is not None]
                # ground the last frame's depth hides whole (under a canopy seen from above): its
                # triangles, not its early-z-rejected fragments, were the cost
                boxes = np.array([g.bounds for _, g in drawn]).reshape(-1, 2, 3)
                if opt.occlusion and drawn:
                    hidden = self.row_clip.boxes(boxes[:, 0], boxes[:, 1])
                    st.clipped["terrain"] += int(hidden.sum())
                    drawn, boxes = [d for d, h in zip(drawn, hidden) if not h], boxes[~hidden]
                fit = self.shadow_map.fit if common.get("shadow_on") else None
                ring = fit.radius if fit is not None else 0.0
                near = in_ring(camera.position, boxes, ring)
                for (key, g), shadowed in zip(drawn, near):
                    c = (self.canopy.get(("far", key)) or self.canopy.get(("horizon", key))) if canopy else None
                    count.add(self.terrain_pass.draw(g, c, shadowed=bool(shadowed)), g.n_indices // 3)
                    st.tiles["terrain"] += 1
        with prof.section("sky") as cost:
            # at the far plane, behind everything drawn
            vp = camera.projection(aspect) @ camera.view()
            set_uniforms(self.sky_prog, {"m_inv_view_proj": np.linalg.inv(vp), "fog_color": opt.fog_color,
                                         "zenith_color": opt.zenith_color, "sun_dir": tuple(light.sun_dir)})
            self.sky_vao.render(moderngl.TRIANGLES, vertices=3)
            _Counter(st, cost).add(1, 1)
        if opt.clip_hidden or opt.occlusion:
            with prof.section("depth readback"):
                self.row_clip.end(camera.position, camera.forward)
        self._depth_key = None   # the next frame's cells come from this frame's depth
        ctx.depth_func = "<"
        return st

    def stale_lighting(self, frame, light: Light, limit: int) -> list:
        """The frame's horizon tiles, nearest first, whose lighting atlas was made for another
        sun: the first ``limit`` of them (all when ``limit`` is negative)."""
        stale = [g for key, _ in frame.horizon if (g := self.horizon.get(key)) is not None
                 and g.relight_vao is not None and not self.horizon_pass.is_relit(g, light)]
        return stale if limit < 0 else stale[:limit]

    def _shadows(self, frame, camera: Camera, light: Light, opt: RenderOptions, count: _Counter) -> dict:
        """The shadow map's receiver uniforms; draws the map first where its fit or casters changed."""
        casters = getattr(frame, "casters", None)
        if not opt.shadows or casters is None or not self.species:
            return {"shadow_on": False}
        fit = self.shadow_map.fit_for(camera.position, light.sun_dir, casters.radius)

        def clouds(f):
            return [(self.species[s].chain[lv], rows)
                    for s, lv, rows in casters.rows(f.basis, f.center, f.half, f.texel)]
        count.add(*self.shadow_map.draw(fit, casters.key, clouds))
        return self.shadow_map.uniforms()

    def occluded(self, camera: Camera, aspect: float, opt: RenderOptions):
        """This frame's test of boxes against the last frame's depth, for :meth:`Scene.frame`:
        (N, 3) lo, hi -> (N,) bool wholly hidden; None when occlusion is off or there is no depth
        to use (the camera moved too far, or none was read)."""
        self._begin_depth(camera, aspect, opt)
        return self.row_clip.boxes if opt.occlusion and self.row_clip.active else None

    def _begin_depth(self, camera: Camera, aspect: float, opt: RenderOptions) -> None:
        """Make this frame's depth cells from the last frame's, once per camera (the scene asks
        for tiles hidden before the renderer draws)."""
        view, proj = camera.view(), camera.projection(aspect)
        key = ((proj @ view).tobytes(), tuple(self.ctx.fbo.size), opt.clip_hidden or opt.occlusion)
        if key == self._depth_key:
            return
        self._depth_key = key
        if opt.clip_hidden or opt.occlusion:
            self.row_clip.begin(view, proj, camera.position, camera.forward, self.ctx.fbo.size)
        else:
            self.row_clip.forget()

    def _draw_billboards(self, rows, clouds, common, opt, mode, dbg, count):
        for g, inst in zip(clouds, rows):
            if g is None or inst is None or len(inst) == 0:
                continue
            band = inst[:, 6] > 0.5 + 1e-6  # threshold above 0.5: still fading in
            keep = np.ones(len(inst), bool)
            if not opt.band:
                keep &= ~band
            if not opt.middle:
                keep &= band
            inst = inst[keep]
            if opt.clip_hidden and self.row_clip.active:
                n = len(inst)
                inst = self.row_clip.instances(g, inst)
                count.stats.clipped["plants"] += n - len(inst)
            with clip_distance(self.ctx, inst[:, INSTANCE_FLOATS:] if inst.shape[1] > INSTANCE_FLOATS else None):
                calls = self.cloud_pass.draw_instances(g, inst, common, mode, dbg("middle"), DEBUG_COLORS["band"])
            count.add(calls, 2 * g.quads * len(inst) if calls else 0)

    def _draw_geometry(self, frame, common, opt, dbg, count):
        for s, inst in zip(self.species, frame.geometry):
            if inst is None or len(inst) == 0:
                continue
            band = inst[:, 6] < 1.0 - 1e-6  # keep fraction below 1: fading out
            keep = np.ones(len(inst), bool)
            if not opt.near:
                keep &= band
            if not opt.band:
                keep &= ~band
            inst = inst[keep]
            calls = self.geometry_pass.draw_instances(s.geometry, inst, common, dbg("near"), DEBUG_COLORS["band"])
            count.add(calls, s.geometry.n_triangles * len(inst) if calls else 0)

    def close(self):
        """Release every GL object the renderer owns, the cached programs of its context too."""
        self._release_species()
        for kind, d in (("far", self.far), ("horizon", self.horizon), ("terrain", self.terrain)):
            for key in list(d):
                self.release(kind, key)
        for p in (self.far_pass, self.surface_source):
            if p is not None:
                p.release_all()
        self.horizon_pass.release_all()
        self.geometry_pass.release_all()
        self.cloud_pass.release_all()
        self.terrain_pass.release_all()
        self._release_surfaces()
        self.sky_vao.release()
        self.row_clip.release()
        self.shadow_map.release()
        release_programs(self.ctx)
