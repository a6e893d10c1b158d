"""The client's renderer: owns every GL program, buffer and texture it uses.

Per frame, back to front: sky, terrain tiles, horizon tiles (one draw each),
merged far tiles (one draw each), then per species one instanced billboard
draw (middle ring and transition band, per-instance alpha threshold) and one
instanced geometry draw per material (near ring and band, per-instance keep
fraction that drops leaves in their crossfade order). So the draw calls are
about far + horizon + terrain tiles + 3 x species + 1.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import moderngl
import numpy as np

from shared.render.camera import Camera
from shared.cloud.asset import LIGHTING_MODES, BillboardCloud
from shared.render.crossfade import fade_ranks
from shared.render.lighting import Light
from shared.plant.model import PlantModel
from shared.render.passes.billboards import BillboardPass, cloud_vertices
from shared.gl.upload import set_uniforms, upload_texture
from shared.render.passes.far_tiles import FarTilePass
from shared.gl.shaders import load_program
from shared.world.terrain import terrain_tile_mesh

DEBUG_COLORS = {  # LOD debug view: near red, band orange, middle green, far blue, horizon violet
    "near": (0.9, 0.15, 0.1), "band": (1.0, 0.6, 0.0), "middle": (0.2, 0.8, 0.2),
    "far": (0.15, 0.35, 0.95), "horizon": (0.6, 0.2, 0.8), "terrain": (0.45, 0.42, 0.38)}
INSTANCE_FLOATS = 7  # x, y, z, scale, cos yaw, sin yaw, keep fraction | alpha threshold


@dataclass
class RenderOptions:
    near: bool = True
    band: bool = True
    middle: bool = True
    far: bool = True
    horizon: bool = True
    terrain: bool = True
    lighting: str = "normal"      # normal | prelit | color
    debug_lod: bool = False
    fog_density: float = 0.0012
    fog_color: tuple = (0.72, 0.79, 0.86)
    zenith_color: tuple = (0.36, 0.52, 0.74)


@dataclass
class FrameStats:
    draw_calls: int = 0
    triangles: int = 0
    plants: dict = field(default_factory=lambda: {"near": 0, "band": 0, "middle": 0})
    tiles: dict = field(default_factory=lambda: {"far": 0, "horizon": 0, "terrain": 0})


class _Species:
    """GL resources of one species: instanced geometry and billboard cloud."""

    def __init__(self, ctx, geo_prog, bb_prog, model: PlantModel, cloud: BillboardCloud,
                 coarse: BillboardCloud | None = None):
        ranks = fade_ranks(model)
        verts = np.hstack([model.positions, model.normals, model.uvs, ranks[:, None]]).astype("f4")
        self.vbo = ctx.buffer(verts.tobytes())
        self.inst_geo = ctx.buffer(reserve=INSTANCE_FLOATS * 4 * 1024, dynamic=True)
        self.parts = []
        for mi, mat in enumerate(model.materials):
            tris = model.triangles[model.material == mi]
            if len(tris) == 0:
                continue
            ibo = ctx.buffer(tris.astype("u4").tobytes())
            vao = ctx.vertex_array(geo_prog, [
                (self.vbo, "3f 3f 2f 1f", "in_position", "in_normal", "in_texcoord_0", "in_rank"),
                (self.inst_geo, "4f 3f/i", "in_instance", "in_yaw_keep")], ibo, skip_errors=True)
            tex = upload_texture(ctx, mat.texture, repeat=not mat.is_leaf, alpha_cutoff=0.5 if mat.is_leaf else None)
            self.parts.append((vao, ibo, tex, mat, tris.size))
        self.triangles = model.n_triangles
        self.full = _CloudGpu(ctx, bb_prog, cloud)
        self.coarse = _CloudGpu(ctx, bb_prog, coarse) if coarse is not None else None

    def release(self):
        for vao, ibo, tex, _, _ in self.parts:
            vao.release(); ibo.release(); tex.release()
        for obj in (self.vbo, self.inst_geo):
            obj.release()
        self.full.release()
        if self.coarse is not None:
            self.coarse.release()


def _fill(buf: moderngl.Buffer, data: np.ndarray) -> None:
    """Write per-frame instance data, growing the buffer when it is too small."""
    raw = np.ascontiguousarray(data, dtype="f4").tobytes()
    if len(raw) > buf.size:
        buf.orphan(max(len(raw), 2 * buf.size))
    buf.write(raw)


class _CloudGpu:
    """An instanced billboard cloud: quads, atlases and a per-frame instance buffer."""

    def __init__(self, ctx, prog, cloud: BillboardCloud):
        verts, tris = cloud_vertices(cloud)
        self.inst = ctx.buffer(reserve=INSTANCE_FLOATS * 4 * 1024, dynamic=True)
        self.vbo = ctx.buffer(verts.tobytes())
        self.ibo = ctx.buffer(tris.tobytes())
        self.vao = ctx.vertex_array(prog, [
            (self.vbo, "3f 3f 2f", "in_position", "in_normal", "in_texcoord_0"),
            (self.inst, "4f 3f/i", "in_instance", "in_yaw_threshold")], self.ibo, skip_errors=True)
        self.textures = [upload_texture(ctx, cloud.color, repeat=False, alpha_cutoff=0.5, alpha_max=254),
                         upload_texture(ctx, cloud.normal, repeat=False),
                         upload_texture(ctx, cloud.prelit, repeat=False, alpha_cutoff=0.5, alpha_max=254)]
        self.indices = tris.size
        self.quads = cloud.n_billboards
        self.materials = cloud.meta.get("materials", {})

    def release(self):
        for obj in (self.vao, self.vbo, self.ibo, self.inst, *self.textures):
            obj.release()


class ForestRenderer:
    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.geo_prog = load_program(ctx, "plant.vert", "plant.frag", {"INSTANCED": 1})
        self.bb_prog = load_program(ctx, "billboard.vert", "billboard.frag", {"INSTANCED": 1})
        self.terrain_prog = load_program(ctx, "terrain.vert", "terrain.frag")
        self.sky_prog = load_program(ctx, "sky.vert", "sky.frag")
        self.sky_vao = ctx.vertex_array(self.sky_prog, [])
        self.horizon_pass = BillboardPass(ctx)
        self.species: list[_Species] = []
        self.far_pass: FarTilePass | None = None
        self.far: dict = {}
        self.horizon: dict = {}
        self.terrain: dict = {}

    # ---- resources -------------------------------------------------------------------
    def set_species(self, models: list[PlantModel], clouds: list[BillboardCloud], coarse: list[BillboardCloud]):
        for s in self.species:
            s.release()
        self.species = [_Species(self.ctx, self.geo_prog, self.bb_prog, m, c, k)
                        for m, c, k in zip(models, clouds, coarse)]
        if self.far_pass is not None:
            self.far_pass.release_all()
        self.far = {}
        self.far_pass = FarTilePass(self.ctx, coarse)

    def has(self, kind: str, key) -> bool:
        return key in {"far": self.far, "horizon": self.horizon, "terrain": self.terrain}[kind]

    def upload(self, kind: str, key, payload) -> int:
        """Upload one tile's payload; returns its GPU bytes (for the upload budget)."""
        # Empty tiles (clearings) are remembered as None: on hand, nothing to draw.
        if kind == "far":
            self.far[key] = self.far_pass.upload(payload) if len(payload.indices) else None
            return payload.nbytes
        if kind == "horizon":
            self.horizon[key] = self.horizon_pass.upload(payload) if payload.n_billboards else None
            return payload.color.nbytes + payload.normal.nbytes
        if kind == "terrain":
            world, level, x, z = payload
            pos, nrm, tris = terrain_tile_mesh(world, x, z, level=level, resolution=16 if level else 24)
            vbo = self.ctx.buffer(np.hstack([pos, nrm]).astype("f4").tobytes())
            ibo = self.ctx.buffer(tris.astype("u4").tobytes())
            vao = self.ctx.vertex_array(self.terrain_prog, [(vbo, "3f 3f", "in_position", "in_normal")], ibo)
            self.terrain[key] = (vao, vbo, ibo, tris.size)
            return vbo.size + ibo.size
        raise ValueError(f"unknown tile kind {kind!r}")

    def release(self, kind: str, key) -> None:
        if kind == "far" and key in self.far:
            g = self.far.pop(key)
            if g is not None:
                self.far_pass.release(g)
        elif kind == "horizon" and key in self.horizon:
            g = self.horizon.pop(key)
            if g is not None:
                self.horizon_pass.release(g)
        elif kind == "terrain" and key in self.terrain:
            for obj in self.terrain.pop(key)[:3]:
                obj.release()

    def gpu_tiles(self) -> dict:
        return {"far": len(self.far), "horizon": len(self.horizon), "terrain": len(self.terrain)}

    # ---- frame -------------------------------------------------------------------------
    def _common(self, camera: Camera, light: Light, aspect: float, opt: RenderOptions) -> dict:
        return {"m_proj": camera.projection(aspect), "m_view": camera.view(), "camera_pos": camera.position,
                "view_forward": camera.forward, "ortho": camera.is_ortho, "fog_origin": camera.position,
                "fog_color": opt.fog_color, "fog_density": float(opt.fog_density), **light.uniforms()}

    def draw(self, frame, camera: Camera, light: Light, aspect: float, opt: RenderOptions) -> FrameStats:
        ctx = self.ctx
        st = FrameStats()
        common = self._common(camera, light, aspect, opt)
        dbg = (lambda k: (*DEBUG_COLORS[k], 0.85)) if opt.debug_lod else (lambda k: (0.0, 0.0, 0.0, 0.0))
        # Front to back: near geometry first, sky last, so that the depth test
        # rejects hidden fragments before they are shaded (llvmpipe pays per fragment).
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<="
        ctx.disable(moderngl.CULL_FACE)
        mode = opt.lighting if opt.lighting in LIGHTING_MODES else "normal"
        self._draw_geometry(frame, common, opt, dbg, st)
        self._draw_billboards(frame, common, opt, mode, dbg, st)
        if opt.far and self.far_pass is not None and frame.far:
            self.far_pass.begin(camera, light, aspect, mode=mode, fog=(opt.fog_color, opt.fog_density),
                                debug_color=dbg("far"))
            for key in frame.far:
                g = self.far.get(key)
                if g is not None:
                    st.draw_calls += self.far_pass.draw(g)
                    st.triangles += g.n_indices // 3
                    st.tiles["far"] += 1
        if opt.horizon:
            for key in frame.horizon:
                g = self.horizon.get(key)
                if g is not None:
                    st.draw_calls += self.horizon_pass.draw(g, camera, light, aspect,
                                                            mode="color" if mode == "prelit" else mode,
                                                            fog=(opt.fog_color, opt.fog_density),
                                                            debug_color=dbg("horizon"))
                    st.triangles += g.n_indices // 3
                    st.tiles["horizon"] += 1
        if opt.terrain:
            set_uniforms(self.terrain_prog, {**common, "debug_color": dbg("terrain")})
            for key in frame.terrain:
                t = self.terrain.get(key)
                if t is not None:
                    t[0].render(moderngl.TRIANGLES, vertices=t[3])
                    st.draw_calls += 1
                    st.triangles += t[3] // 3
                    st.tiles["terrain"] += 1
        # sky, at the far plane, behind everything drawn
        vp = camera.projection(aspect) @ camera.view()
        set_uniforms(self.sky_prog, {"m_inv_view_proj": np.linalg.inv(vp), "fog_color": opt.fog_color,
                                     "zenith_color": opt.zenith_color, "sun_dir": tuple(light.sun_dir)})
        self.sky_vao.render(moderngl.TRIANGLES, vertices=3)
        st.draw_calls += 1
        ctx.depth_func = "<"
        return st

    def _draw_billboards(self, frame, common, opt, mode, dbg, st):
        prog = self.bb_prog
        set_uniforms(prog, {**common, "texture0": 0, "texture1": 1, "texture2": 2, "alpha_cutoff": 0.5,
                            "lighting_mode": LIGHTING_MODES.index(mode)})
        jobs = [(s.full, inst) for s, inst in zip(self.species, frame.billboards)]
        if frame.coarse is not None:
            jobs += [(s.coarse, inst) for s, inst in zip(self.species, frame.coarse) if s.coarse is not None]
        for g, inst in jobs:
            if inst is None or len(inst) == 0:
                continue
            band = inst[:, 6] > 0.5 + 1e-6
            keep = np.ones(len(inst), bool)
            if not opt.band:
                keep &= ~band
            if not opt.middle:
                keep &= band
            inst = inst[keep]
            if len(inst) == 0:
                continue
            _fill(g.inst, inst)
            for i, t in enumerate(g.textures):
                t.use(i)
            leaf = g.materials.get("leaf", {"specular": 0.08, "shininess": 24.0, "translucency": 0.5})
            bark = g.materials.get("bark", {"specular": 0.15, "shininess": 12.0})
            set_uniforms(prog, {"leaf_material": (leaf["specular"], leaf["shininess"], leaf["translucency"]),
                                "bark_material": (bark["specular"], bark["shininess"], 0.0),
                                "debug_color": dbg("middle"), "debug_band_color": DEBUG_COLORS["band"]})
            g.vao.render(moderngl.TRIANGLES, vertices=g.indices, instances=len(inst))
            st.draw_calls += 1
            st.triangles += 2 * g.quads * len(inst)

    def _draw_geometry(self, frame, common, opt, dbg, st):
        prog = self.geo_prog
        set_uniforms(prog, {**common, "texture0": 0})
        for s, inst in zip(self.species, frame.geometry):
            if inst is None or len(inst) == 0:
                continue
            band = inst[:, 6] < 1.0 - 1e-6
            keep = np.ones(len(inst), bool)
            if not opt.near:
                keep &= band
            if not opt.band:
                keep &= ~band
            inst = inst[keep]
            if len(inst) == 0:
                continue
            _fill(s.inst_geo, inst)
            for vao, _, tex, mat, n in s.parts:
                tex.use(0)
                set_uniforms(prog, {"alpha_cutoff": 0.5 if mat.is_leaf else 0.0, "specular": mat.specular,
                                    "shininess": mat.shininess, "translucency": mat.translucency,
                                    "two_sided": mat.is_leaf, "debug_color": dbg("near"),
                                    "debug_band_color": DEBUG_COLORS["band"]})
                vao.render(moderngl.TRIANGLES, vertices=n, instances=len(inst))
                st.draw_calls += 1
            st.triangles += s.triangles * len(inst)

    def close(self):
        """Release every GL object the renderer owns."""
        for s in self.species:
            s.release()
        self.species = []
        for kind, d in (("far", self.far), ("horizon", self.horizon), ("terrain", self.terrain)):
            for key in list(d):
                self.release(kind, key)
        if self.far_pass is not None:
            self.far_pass.release_all()
        self.horizon_pass.release_all()
        self.sky_vao.release()
