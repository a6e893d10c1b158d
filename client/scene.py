"""What the client has on hand, per tile and LOD class; no GL handles.

Tiles arrive decoded (:mod:`client.decode`). The scene keeps them in LRU order under
a memory bound (tiles of the current tile set are never evicted), and each
frame turns the instance tiles in view into per-species instance arrays:
geometry (near ring and band, with a keep fraction) and billboards (band and
middle ring, with an alpha threshold), after the paper's crossfade.
"""
from __future__ import annotations

import time
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from shared.wire.messages import TileRef
from shared.world.tiles import NEAR, LodConfig
from shared.render.crossfade import alpha_threshold, band_state, cloud_levels, keep_fraction, timed_cloud_levels
from shared.render.slice_cut import SliceCut, cut_step, follow_eye, on_slabs
from shared.plant.species import get_species
from shared.world.far_tile import far_species_mask

from .shadow_casters import ShadowCasters

@dataclass
class Tile:
    """One tile on hand: decoded payload, its size in bytes and its (2, 3) bounds for culling."""

    key: TileRef
    lod: int
    payload: object       # arrays (instances), FarTile or BillboardCloud
    nbytes: int
    bounds: np.ndarray    # (2, 3) box, for culling
    canopy: tuple | None = None  # a far or horizon tile's leaf-area grid (client.decode)
    surface: object = None       # an instance tile's plants as a FarTile, for its canopy surface (client.decode)
    all_in_surface: bool | None = None  # every plant of a species the surface holds (Scene, cached)


@dataclass
class Frame:
    """What one frame draws, per species and per tile; built by :meth:`Scene.frame`, no GL handles.

    Per-species instance rows are (N, 7) float32: x, y, z, scale, cos yaw, sin yaw and
    the crossfade value (keep fraction for geometry, alpha threshold for billboards).
    ``far`` and ``horizon`` list (:class:`TileRef`, alpha threshold) pairs, 0.5 unless the tile
    is crossfading between far tile and slices; ``surfaces`` (:class:`TileRef`, share) pairs of
    the canopy surfaces drawn, nearest first: share in (0, 1] is their part of the slice
    crossfade, and each fragment's share of the crossfade with the plants follows its distance
    and dip over ``surface_ramp`` (``LodConfig.surface_ramp``, ``surface_fade_t``);
    ``terrain`` lists (level, x, z) keys. A base tile that meets the slice band comes as its plants
    and its slices: each plant and each slice fragment shows by its share of ``slice_cut``
    (:class:`shared.render.slice_cut.SliceCut`); ``sliced`` holds those slices' refs.
    """

    geometry: list        # per species (N, 7) float32 or None
    billboards: list      # per species, per cloud chain level (finest first): (M, 7) float32 or None
    occluded: int = 0     # middle-ring instance tiles left out as hidden by the last frame's depth
    far: list = field(default_factory=list)
    horizon: list = field(default_factory=list)
    surfaces: list = field(default_factory=list)
    surface_ramp: tuple = (0.0, 1.0, 0.0, 1.0)
    sliced: set = field(default_factory=set)  # horizon TileRefs whose fragments show by their share of slice_cut
    slice_cut: SliceCut | None = None         # where the sliced tiles' plants give way to their slices
    terrain: list = field(default_factory=list)
    plants: dict = field(default_factory=dict)
    casters: ShadowCasters | None = None  # the sun shadow map's plants (all near and middle ones on hand)


def frustum_planes(vp: np.ndarray) -> np.ndarray:
    """(6, 4) inward planes (a, b, c, d) of a view-projection matrix (Gribb-Hartmann)."""
    r = vp
    planes = np.array([r[3] + r[0], r[3] - r[0], r[3] + r[1], r[3] - r[1], r[3] + r[2], r[3] - r[2]])
    return planes / np.linalg.norm(planes[:, :3], axis=1, keepdims=True)


def boxes_visible(planes: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(K,) bool: axis-aligned boxes (K, 3) not entirely outside any plane."""
    pos = np.where(planes[None, :, :3] >= 0, hi[:, None, :], lo[:, None, :])  # the box's most inward corner
    return np.all(np.einsum("kpc,pc->kp", pos, planes[:, :3]) + planes[None, :, 3] >= 0, axis=1)


class Scene:
    """The tiles on hand for one world, under a memory bound, and the per-frame LOD split.

    ``lod`` is the server's :class:`LodConfig` (from its welcome): the per-plant rings
    (``plant_near``, ``plant_band_ratio``, ``cloud_switch_px``, ``cloud_fade``, ``min_pixels``) come from there.
    """

    def __init__(self, world, lod: LodConfig | None = None, memory_bytes: int = 512 << 20, levels: int = 2):
        lod = lod or LodConfig()
        if not 1 <= int(levels) <= len(lod.cloud_switch_px) + 1:
            raise ValueError(f"levels {levels!r}: the LOD config switches between at most "
                             f"{len(lod.cloud_switch_px) + 1} cloud levels")
        self.levels = int(levels)
        self.world = world
        self.lod = lod
        self.memory_bytes = int(memory_bytes)
        self.tiles: "OrderedDict[TileRef, Tile]" = OrderedDict()
        self.wanted: list = []          # the current tile set, nearest first: (key, lod, distance)
        self.wanted_keys: set = set()
        self.heights = np.array([get_species(r.species).height for r in world.species])
        # Small plants switch to billboards early: their geometry is dense and their
        # parallax small (the paper's last open problem is exactly this cost).
        self.near = np.clip(1.5 * self.heights, 4.0, lod.plant_near)
        # the species a canopy surface holds (client/decode.py): small plants stay plants under it
        self.in_surface = far_species_mask(self.heights, 0)
        self.band = np.maximum(lod.plant_band_ratio * self.near, 3.0)
        self.bytes = 0
        self._cut_state = None          # the slice cut's state (slice_cut.follow_eye): _slice_cut

    # ---- tiles ---------------------------------------------------------------------
    def put(self, ref: TileRef, lod: int, payload, nbytes: int, bounds: np.ndarray, canopy=None,
            surface=None) -> Tile:
        """Keep one decoded tile (:mod:`client.decode`), replacing an older copy."""
        old = self.tiles.pop(ref, None)
        if old is not None:
            self.bytes -= old.nbytes
        t = Tile(ref, int(lod), payload, int(nbytes), np.asarray(bounds, float), canopy, surface)
        self.tiles[ref] = t
        self.bytes += t.nbytes
        return t

    def set_tileset(self, tiles: list) -> None:
        """``tiles``: [(level, x, z, kind, lod, distance)] as the server's tileset message."""
        self.wanted = [(TileRef(*t[:4]), int(t[4]), float(t[5])) for t in tiles]
        self.wanted_keys = {w[0] for w in self.wanted}
        for key in self.wanted_keys:
            if key in self.tiles:
                self.tiles.move_to_end(key)

    def evict(self) -> list[TileRef]:
        """Drop least recently used tiles outside the tile set until under the bound."""
        removed = []
        for key in list(self.tiles):
            if self.bytes <= self.memory_bytes:
                break
            if key in self.wanted_keys:
                continue
            t = self.tiles.pop(key)
            self.bytes -= t.nbytes
            removed.append(key)
        return removed

    def have(self) -> list[TileRef]:
        """Every tile on hand (the hello of a reconnect lists them)."""
        return list(self.tiles)

    # ---- per frame -------------------------------------------------------------------
    def _all_in_surface(self, tile: Tile) -> bool:
        """Whether every plant of an instance tile is of a species its canopy surface holds (cached)."""
        if tile.all_in_surface is None:
            tile.all_in_surface = bool(self.in_surface[tile.payload["species"]].all())
        return tile.all_in_surface

    def surface_tiles(self, refs: list, camera_pos, focal_px: float, surfaces: dict) -> tuple[np.ndarray, np.ndarray]:
        """Which of tiles ``refs`` draw their canopy surface and which need no plant of theirs: (N,)
        bool each. ``surfaces``: ref -> (the surface's (2, 3) box, the height 90 % of its crowns'
        tops stay under); tiles without one do neither.

        Drawn: some part of the box lies beyond the surface's distance and the eye looks down on
        most crowns' tops steeply enough somewhere (their dip at the box's nearest point passes
        the ramp's start; else every fragment would be discarded, at a cost). Alone: the
        surface's share (LodConfig.surface_fade_t) is whole even at the box's nearest point and
        at its farthest with its highest crown (the shallowest dip).
        """
        have = np.array([r in surfaces for r in refs], bool)
        draw, alone = np.zeros(len(refs), bool), np.zeros(len(refs), bool)
        if not have.any():
            return draw, alone
        eye = np.asarray(camera_pos, np.float64)
        boxes = np.array([surfaces[r][0] for r, h in zip(refs, have) if h], np.float64)   # (M, 2, 3)
        tops = np.array([surfaces[r][1] for r, h in zip(refs, have) if h], np.float64)
        near = np.linalg.norm(np.maximum(np.maximum(boxes[:, 0] - eye, eye - boxes[:, 1]), 0.0), axis=1)
        far = np.linalg.norm(np.maximum(np.abs(boxes[:, 0] - eye), np.abs(boxes[:, 1] - eye)), axis=1)
        b = self.lod.surface_distance(focal_px, self.world.tile_size)
        steepest = np.degrees(np.arcsin(np.clip((eye[1] - tops) / np.maximum(near, 1e-6), -1.0, 1.0)))
        draw[have] = (far > b) & (steepest > self.lod.surface_dip[0])
        fade = self.lod.surface_fade_t
        alone[have] = np.minimum(fade(near, np.inf, focal_px, self.world.tile_size),
                                 fade(far, eye[1] - boxes[:, 1, 1], focal_px, self.world.tile_size)) >= 1.0
        return draw, alone

    def _cloud_levels(self, payloads: list, size_px: np.ndarray, now: float) -> tuple[np.ndarray, np.ndarray]:
        """Each plant's chain level and crossfade (:func:`cloud_levels` by size, or with
        ``cloud_fade_s`` in time: :func:`timed_cloud_levels`, its state kept in each tile's payload)."""
        switches, lod = self.lod.cloud_switch_px[:self.levels - 1], self.lod
        if lod.cloud_fade_s <= 0:
            return cloud_levels(size_px, switches, lod.cloud_fade)
        for p in payloads:
            if "cloud_state" not in p:  # (level, previous level, when the change began); -1: not seen
                n = len(p["pos"])
                p["cloud_state"] = (np.full(n, -1, np.int64), np.full(n, -1, np.int64), np.full(n, -np.inf))
        state = [np.concatenate([p["cloud_state"][i] for p in payloads]) for i in range(3)]
        lo, fade, new = timed_cloud_levels(size_px, switches, lod.cloud_fade, lod.cloud_fade_s, now, *state)
        cuts = np.cumsum([len(p["pos"]) for p in payloads])[:-1]
        for p, *parts in zip(payloads, *(np.split(a, cuts) for a in new)):
            p["cloud_state"] = tuple(parts)
        return lo, fade

    def _slice_cut(self, eye, focal_px: float, now: float) -> SliceCut:
        """This frame's cut between the sliced tiles' plants and slices (``LodConfig.slice_fade_s``
        in time, its state kept here; else the band by distance)."""
        lod, ts = self.lod, self.world.tile_size
        step = cut_step(lod, focal_px, ts)
        if lod.slice_fade_s <= 0 or step <= 0:
            lo, hi = lod.slice_band(focal_px, ts)
            self._cut_state = None
            return SliceCut.by_distance(eye, lo, hi - lo)
        cut, self._cut_state = follow_eye(self._cut_state, eye, lod.far_boundary(focal_px, ts), step,
                                          lod.slice_fade_s, now)
        return cut

    def frame(self, camera_pos, view_proj: np.ndarray, focal_px: float, occluded=None,
              surfaces=None, slices: bool = True, now: float | None = None) -> Frame:
        """Split the tiles in view into per-species instance rows and tile lists.

        camera_pos (3,), view_proj (4, 4) row-major, focal_px pixels per metre at 1 m;
        ``occluded``: None, or a test of boxes, (N, 3) lo and hi -> (N,) bool wholly hidden (the
        renderer's :meth:`~client.renderer.ForestRenderer.occluded`): the middle ring's tiles it
        hides are left out (the near ring's never are: it is what hides the rest); ``surfaces``:
        {TileRef: ((2, 3) box, crown top y)} of the canopy surfaces on hand (the renderer's), which replace
        their tile's plants or far tile where :meth:`surface_tiles` says. ``slices`` False: the plants
        of tiles the slice band meets are drawn whole and those tiles' slices not at all (the
        benchmarks' geometry references). ``now``: the clock (seconds; default
        ``time.monotonic()``) that times the cloud levels' and the slice cut's crossfades
        (``LodConfig.cloud_fade_s``, ``slice_fade_s``).
        All plants of the visible instance tiles go through one vectorised pass.
        """
        now = time.monotonic() if now is None else float(now)
        surfaces = surfaces or {}
        planes = frustum_planes(view_proj)
        n_species, n_levels = len(self.heights), self.levels
        out = Frame([None] * n_species, [[None] * n_levels for _ in range(n_species)])
        counts = {"near": 0, "band": 0, "middle": 0}
        cam = np.asarray(camera_pos, np.float32)
        cut = out.slice_cut = self._slice_cut(cam, focal_px, now)
        inst = [(k, lod) for k, lod, _ in self.wanted if k.kind == "instances" and k in self.tiles]
        # a tile's plants give way to its slices only once those are on hand (else: a hole)
        slices_of = {k: h for k, _ in inst if (h := k._replace(kind="horizon")) in self.wanted_keys and h in self.tiles}
        sliced = set(slices_of.values()) if slices else set()
        left_out = set() if slices else set(slices_of.values())
        tiles, per_tile = [], []  # payloads; (plants, surface drawn, fading into slices) of each
        slab_src = []             # each of those tiles' slices (a BillboardCloud), if it fades into them
        if inst:
            lo = np.array([self.tiles[k].bounds[0] for k, _ in inst])
            hi = np.array([self.tiles[k].bounds[1] for k, _ in inst])
            drawn, alone = self.surface_tiles([k for k, _ in inst], cam, focal_px, surfaces)
            hidden = np.zeros(len(inst), bool)
            middle = np.flatnonzero([lod != NEAR for _, lod in inst])
            if occluded is not None and len(middle):
                hidden[middle] = occluded(lo[middle], hi[middle])
            for (k, lod), v, d, a, h in zip(inst, boxes_visible(planes, lo, hi), drawn, alone, hidden):
                if not v or not len(self.tiles[k].payload["pos"]):
                    continue
                if d:
                    out.surfaces.append((k, 1.0))
                if d and a and self._all_in_surface(self.tiles[k]):
                    continue  # the surface alone (its small plants, if any, still go through below)
                if h:
                    out.occluded += 1
                else:
                    tiles.append(self.tiles[k].payload)
                    per_tile.append((len(self.tiles[k].payload["pos"]), bool(d), slices_of.get(k) in sliced))
                    slab_src.append(self.tiles[slices_of[k]].payload if slices_of.get(k) in sliced else None)
        if tiles:
            pos, scale, cos, sin, sp = (np.concatenate([p[f] for p in tiles])
                                        for f in ("pos", "scale", "cos", "sin", "species"))
            dist = np.linalg.norm(pos - cam, axis=1)
            # Plants give way to their tile's surface by the distance and dip of their crown's top, as
            # its fragments do in surface.frag: the clouds' alpha threshold rises as the surface
            # shows, and they are gone where it is whole
            n_tile, drawn_tile, fading_tile = (np.array(v) for v in zip(*per_tile))
            ws = np.flatnonzero(np.repeat(drawn_tile, n_tile) & self.in_surface[sp])
            t_p = np.zeros(len(pos))
            if len(ws):  # only the plants of tiles with a surface drawn (a walk has none: no cost)
                top = pos[ws].astype(np.float64)
                top[:, 1] += self.heights[sp[ws]] * scale[ws]
                t_p[ws] = self.lod.surface_fade_t(np.linalg.norm(top - cam, axis=1), cam[1] - top[:, 1],
                                                  focal_px, self.world.tile_size)
            # and to their tile's slices by their share of the cut, as the slices' fragments show
            t_s = np.zeros(len(pos))
            fs = np.flatnonzero(np.repeat(fading_tile, n_tile))
            if len(fs):
                tile_of = np.repeat(np.arange(len(n_tile)), n_tile)[fs]
                t_s[fs] = cut.share(on_slabs(pos[fs], self.heights[sp[fs]] * scale[fs], cam, slab_src, tile_of))
            floor = 0.5 + 0.5 * np.maximum(t_p, t_s)
            size_px = self.heights[sp] * scale * focal_px / np.maximum(dist, 1e-3)
            alive = (size_px >= self.lod.min_pixels) & (t_p < 1.0) & (t_s < 1.0)
            # per-species rings: the state is computed in units of each species' band
            state = band_state((dist - self.near[sp]) / self.band[sp], 0.0, 1.0)
            geo = alive & (state < 5)
            bb = alive & (state > 0)
            counts["near"] = int(np.count_nonzero(geo & (state == 0)))
            counts["band"] = int(np.count_nonzero(geo & (state > 0)))
            counts["middle"] = int(np.count_nonzero(bb & (state == 5)))
            base = np.maximum(alpha_threshold(state), floor)
            level, fade = self._cloud_levels(tiles, size_px, now)
            both = bb & (fade > 0)  # crossfading between two chain levels
            i_geo, i_bb, i_next = np.flatnonzero(geo), np.flatnonzero(bb), np.flatnonzero(both)
            idx = np.concatenate([i_geo, i_bb, i_next])
            value = np.concatenate([keep_fraction(state[i_geo]),
                                    np.maximum(base[i_bb], 0.5 + 0.5 * fade[i_bb]),
                                    np.maximum(base[i_next], 1.0 - 0.5 * fade[i_next])])
            # groups: geometry per species, then billboards per (species, level)
            group = np.concatenate([sp[i_geo], n_species + sp[i_bb] * n_levels + level[i_bb],
                                    n_species + sp[i_next] * n_levels + level[i_next] + 1])
            order = np.lexsort((dist[idx], group))  # front to back within each group
            idx, value, group = idx[order], value[order], group[order]
            rows = np.column_stack([pos[idx], scale[idx], cos[idx], sin[idx], value]).astype(np.float32)
            edges = np.searchsorted(group, np.arange(n_species * (1 + n_levels) + 1))
            for g in np.flatnonzero(np.diff(edges)):
                part = rows[edges[g]:edges[g + 1]]
                if g < n_species:
                    out.geometry[g] = part
                else:
                    s, lv = divmod(g - n_species, n_levels)
                    out.billboards[s][lv] = part
        # Tiles the server lists both as far tile and as slices are inside the slice band:
        # the far tile's alpha threshold rises 0.5 -> 1.0 while the slices' falls 1.0 -> 0.5.
        both = ({k.key for k, _, _ in self.wanted if k.kind == "far"}
                & {k.key for k, _, _ in self.wanted if k.kind == "horizon"})
        for kind, lst in (("far", out.far), ("horizon", out.horizon)):
            entries = [(k, d) for k, _, d in self.wanted if k.kind == kind and k in self.tiles and k not in left_out]
            if not entries:
                continue
            lo = np.array([self.tiles[k].bounds[0] for k, _ in entries])
            hi = np.array([self.tiles[k].bounds[1] for k, _ in entries])
            fade = self.lod.slice_fade_t([d for _, d in entries], focal_px, self.world.tile_size)
            drawn, alone = (self.surface_tiles([k for k, _ in entries], cam, focal_px, surfaces) if kind == "far"
                            else (np.zeros(len(entries), bool),) * 2)
            for (k, _), v, f, d, a in zip(entries, boxes_visible(planes, lo, hi), fade, drawn, alone):
                if not v:
                    continue
                f = f if k.key in both else 0.0
                if d and f < 1:  # the surface takes the far tile's part of the slice crossfade
                    out.surfaces.append((k, float(1.0 - f)))
                if d and a:
                    continue
                # a far tile is one draw, its merged plants cannot fade one by one: drawn whole until
                # its surface is, it hides nothing of it (the surface lies on its crowns' tops)
                thr = 0.5 if k.key not in both else (0.5 + 0.5 * f if kind == "far" else 1.0 - 0.5 * f)
                lst.append((k, float(thr)))
        out.sliced = sliced
        out.surface_ramp = self.lod.surface_ramp(focal_px, self.world.tile_size)
        out.terrain = [k.key for k, _, _ in self.wanted]
        out.plants = counts
        out.casters = ShadowCasters(self)
        return out
