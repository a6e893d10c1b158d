"""The plants that cast the sun's shadow map: every plant of the near and middle rings on hand.

Not only those in view: a tree behind the camera shadows the ground in front of
it, and an occluded tile still shadows its neighbours. No GL handles; the rows
are computed only when the renderer draws the map again (its cache missed).
"""
from __future__ import annotations

import numpy as np

from shared.render.crossfade import cloud_levels

MIN_TEXELS = 3.0  # plants shorter than this many shadow-map texels cast no shadow the map could show


class ShadowCasters:
    """The caster set of one frame: ``key`` changes when the instance tiles on hand change."""

    def __init__(self, scene):
        self.scene = scene
        self.refs = [k for k, _, _ in scene.wanted if k.kind == "instances" and k in scene.tiles]
        self.key = frozenset(self.refs)
        self.radius = self.radius_of(scene.lod, scene.world)

    @staticmethod
    def radius_of(lod, world) -> float:
        """Metres around the camera the map covers: middle-ring tiles are those whose nearest point
        is within ``middle_distance``, so their far corners lie up to a tile diagonal beyond it."""
        return float(lod.middle_distance + np.sqrt(2.0) * world.tile_size)

    def rows(self, basis, center, half: float, texel: float) -> list[tuple[int, int, np.ndarray]]:
        """[(species, cloud level, (N, 7) instance rows)] of the plants whose crowns reach into the
        map's square (``basis`` (3, 3) rows right, up, sun; ``center`` (u, v); ``half`` metres),
        each at the chain level its height in texels of ``texel`` metres calls for."""
        sc = self.scene
        tiles = [sc.tiles[k].payload for k in self.refs]
        tiles = [p for p in tiles if len(p["pos"])]
        if not tiles:
            return []
        pos, scale, cos, sin, sp = (np.concatenate([p[f] for p in tiles]) for f in ("pos", "scale", "cos", "sin",
                                                                                     "species"))
        height = sc.heights[sp] * scale
        uv = pos @ np.asarray(basis, np.float64)[:2].T - np.asarray(center)
        inside = np.all(np.abs(uv) <= half + height[:, None], axis=1) & (height >= MIN_TEXELS * texel)
        pos, scale, cos, sin, sp, height = (a[inside] for a in (pos, scale, cos, sin, sp, height))
        level, _ = cloud_levels(height / texel, sc.lod.cloud_switch_px[:sc.levels - 1], sc.lod.cloud_fade)
        # nearest the sun first: the depth test then rejects most hidden fragments before their coverage fetch
        order = np.argsort(-(pos @ np.asarray(basis, np.float64)[2]), kind="stable")
        pos, scale, cos, sin, sp, level = (a[order] for a in (pos, scale, cos, sin, sp, level))
        rows = np.column_stack([pos, scale, cos, sin, np.full(len(pos), 0.5)]).astype(np.float32)
        out = []
        for s in np.unique(sp):
            for lv in np.unique(level[sp == s]):
                out.append((int(s), int(lv), rows[(sp == s) & (level == lv)]))
        return out
