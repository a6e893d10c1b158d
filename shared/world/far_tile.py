"""Merged far tiles: every plant of a tile as its species' coarse billboard cloud,
in one vertex/index buffer, drawn with one call (paper: "square tiles in the
background ... displayed with a single rendercall per tile").

Vertex layout (16 bytes), compact because far tiles dominate what streams:

    position  3 x uint16   quantised inside the tile's bounding box
    uv        2 x uint16   within the species' atlas layer, / 65535
    normal    3 x int8     the rotated quad normal, / 127
    layer     uint8        texture-array layer = species slot
    rotation  2 x int8     cos, sin of the plant's yaw (normal textures are object space), / 127

Pure numpy; holds no GL handles.
"""
from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from shared.wire import npzio
from shared.cloud.asset import BillboardCloud
from shared.cloud.cards import cloud_cards

VERTEX_DTYPE = np.dtype([("position", "<u2", 3), ("uv", "<u2", 2), ("normal", "i1", 3),
                         ("layer", "u1"), ("rotation", "i1", 2)])
VERTEX_FORMAT = "3u2 2u2 3i1 1u1 2i1"
FORMAT_VERSION = 1


def far_species_mask(heights: np.ndarray, level: int) -> np.ndarray:
    """(S,) bool: which species a far tile of ``level`` keeps, by plant height (m).

    Small plants vanish first: ground plants never reach far tiles (sub-pixel
    beyond the middle ring), shrubs stay at level 0 only, trees everywhere.
    """
    return np.asarray(heights, np.float64) >= (2.0 if level == 0 else 8.0)


def yaw_matrices(rotation: np.ndarray) -> np.ndarray:
    """(N,) yaw angles (radians about +Y) -> (N, 3, 3) rotation matrices."""
    c, s = np.cos(rotation), np.sin(rotation)
    m = np.zeros((len(rotation), 3, 3))
    m[:, 0, 0], m[:, 0, 2] = c, s
    m[:, 1, 1] = 1.0
    m[:, 2, 0], m[:, 2, 2] = -s, c
    return m


@dataclass(eq=False)
class FarTile:
    """One merged tile: ``vertices`` (V,) VERTEX_DTYPE, ``indices`` (I,) uint32,
    ``bounds`` (2, 3) float32 box the positions are quantised in."""

    vertices: np.ndarray
    indices: np.ndarray
    bounds: np.ndarray
    n_plants: int
    layers: list  # cloud ids, one per texture-array layer
    meta: dict

    def positions(self) -> np.ndarray:
        """(V, 3) float32 dequantised positions (for tests and CPU culling)."""
        lo, hi = self.bounds
        return (lo + self.vertices["position"].astype(np.float32) / 65535.0 * (hi - lo)).astype(np.float32)

    @property
    def nbytes(self) -> int:
        return self.vertices.nbytes + self.indices.nbytes

    def to_bytes(self) -> bytes:
        header = {"format": "cloudforest.fartile", "version": FORMAT_VERSION, "n_plants": self.n_plants,
                  "layers": self.layers, "meta": self.meta}
        return npzio.dumps({"header": np.frombuffer(json.dumps(header, sort_keys=True).encode(), np.uint8),
                            "vertices": self.vertices.view(np.uint8), "indices": self.indices,
                            "bounds": self.bounds}, compress=False)

    @classmethod
    def from_bytes(cls, data: bytes) -> "FarTile":
        try:
            z = npzio.loads(data)
            header = json.loads(bytes(z["header"]).decode())
            raw = z["vertices"]
            if raw.size % VERTEX_DTYPE.itemsize:
                raise ValueError("vertex data length is not a multiple of the vertex size")
            verts = raw.view(VERTEX_DTYPE).reshape(-1)
            idx = z["indices"].astype(np.uint32)
            bounds = z["bounds"].astype(np.float32)
        except Exception as err:
            raise ValueError(f"not a cloudforest far-tile payload: {err}") from err
        if header.get("format") != "cloudforest.fartile" or header.get("version") != FORMAT_VERSION:
            raise ValueError("unsupported far-tile payload")
        if len(idx) and idx.max() >= len(verts):
            raise ValueError("far-tile indices out of range")
        return cls(verts, idx, bounds, int(header["n_plants"]), list(header["layers"]), header["meta"])


def merge_far_tile(clouds: list[BillboardCloud], positions: np.ndarray, rotation: np.ndarray, scale: np.ndarray,
                   species: np.ndarray, meta: dict | None = None) -> FarTile:
    """Merge plants into one tile.

    clouds   : one coarse cloud per species slot (its layer in the texture array)
    positions: (N, 3) plant base points, world metres
    rotation : (N,) yaw radians; scale: (N,) uniform scale; species: (N,) slot index
    """
    positions = np.asarray(positions, np.float64).reshape(-1, 3)
    n = len(positions)
    rotation = np.asarray(rotation, np.float64).reshape(n)
    scale = np.asarray(scale, np.float64).reshape(n)
    species = np.asarray(species, np.int64).reshape(n)
    if n and (species.min() < 0 or species.max() >= len(clouds)):
        raise ValueError(f"species slots must be in [0, {len(clouds)}), got [{species.min()}, {species.max()}]")
    if not np.all(np.isfinite(positions)):
        raise ValueError("positions must be finite")
    parts_pos, parts_uv, parts_nrm, parts_layer, parts_rot, parts_idx = [], [], [], [], [], []
    base = 0
    for slot, cloud in enumerate(clouds):
        sel = np.flatnonzero(species == slot)
        if len(sel) == 0 or cloud.n_billboards == 0:
            continue
        cards = cloud_cards(cloud)                                        # tight polygons, not rectangles
        nv = len(cards.positions)
        rot = yaw_matrices(rotation[sel])                                  # (P, 3, 3)
        world = (np.einsum("pij,vj->pvi", rot, cards.positions.astype(np.float64)) * scale[sel, None, None]
                 + positions[sel, None, :])
        nrm = np.einsum("pij,vj->pvi", rot, cards.normals.astype(np.float64))
        parts_pos.append(world.reshape(-1, 3))
        parts_uv.append(np.broadcast_to(cards.uvs[None], (len(sel), nv, 2)).reshape(-1, 2))
        parts_nrm.append(nrm.reshape(-1, 3))
        parts_layer.append(np.full(len(sel) * nv, slot, np.uint8))
        yaw = np.stack([np.cos(rotation[sel]), np.sin(rotation[sel])], 1)
        parts_rot.append(np.repeat(yaw, nv, axis=0))
        offsets = base + nv * np.arange(len(sel), dtype=np.int64)
        parts_idx.append((cards.triangles.astype(np.int64)[None] + offsets[:, None, None]).reshape(-1))
        base += nv * len(sel)
    if parts_pos:
        pos = np.concatenate(parts_pos)
        lo, hi = pos.min(0), pos.max(0)
        hi = np.maximum(hi, lo + 1e-3)
    else:
        pos = np.zeros((0, 3))
        lo, hi = np.zeros(3), np.ones(3)
    v = np.zeros(len(pos), VERTEX_DTYPE)
    if len(pos):
        v["position"] = np.round((pos - lo) / (hi - lo) * 65535.0).astype(np.uint16)
        v["uv"] = np.round(np.clip(np.concatenate(parts_uv), 0, 1) * 65535.0).astype(np.uint16)
        v["normal"] = np.round(np.concatenate(parts_nrm) * 127.0).astype(np.int8)
        v["layer"] = np.concatenate(parts_layer)
        v["rotation"] = np.round(np.concatenate(parts_rot) * 127.0).astype(np.int8)
    idx = np.concatenate(parts_idx).astype(np.uint32) if parts_idx else np.zeros(0, np.uint32)
    return FarTile(v, idx, np.stack([lo, hi]).astype(np.float32), n, [c.id for c in clouds], meta or {})
