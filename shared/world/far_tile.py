"""Merged far tiles: every plant of a tile as its species' coarse billboard cloud,
in one vertex/index buffer, drawn with one call (paper: "square tiles in the
background ... displayed with a single rendercall per tile").

Vertex layout (16 bytes), compact because far tiles dominate what streams:

    position  3 x uint16   quantised inside the tile's bounding box
    uv        2 x uint16   within the species' atlas layer, / 65535
    normal    3 x int8     the rotated quad normal, / 127
    layer     uint8        texture-array layer = species slot
    rotation  2 x int8     cos, sin of the plant's yaw (normal textures are object space), / 127

On the wire a far tile travels as its plant list (:func:`encode_far_plants`, 11
bytes a plant) and the receiver merges it with the coarse clouds it already holds
(:func:`decode_far_tile`): about 100x fewer bytes than the merged vertices.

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
PLANTS_FORMAT = "cloudforest.farplants"
# One plant of a far tile's plant list: x, z in the tile's square, y in its height range,
# yaw over a turn, scale over the tile's scale range (all / 65535), species slot.
PLANT_DTYPE = np.dtype([("x", "<u2"), ("y", "<u2"), ("z", "<u2"), ("yaw", "<u2"), ("scale", "<u2"),
                        ("species", "u1")])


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
        # (P, 3, 3) @ (3, V) as one BLAS-shaped product: einsum took a third of a merge
        world = (np.matmul(rot, cards.positions.astype(np.float64).T).transpose(0, 2, 1) * scale[sel, None, None]
                 + positions[sel, None, :])
        nrm = np.matmul(rot, cards.normals.astype(np.float64).T).transpose(0, 2, 1)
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


def encode_far_plants(bounds_xz, positions: np.ndarray, rotation: np.ndarray, scale: np.ndarray,
                      species: np.ndarray, layers: list, meta: dict | None = None) -> bytes:
    """A far tile as its plant list: quantised plants and the coarse clouds they merge.

    bounds_xz : (x0, z0, x1, z1) the tile's square, metres; every plant lies inside
    positions (N, 3), rotation (N,) yaw radians, scale (N,), species (N,) slot into ``layers``
    layers    : the coarse cloud id of every species slot (what :func:`decode_far_tile` merges)
    Quantisation: x, z to side / 65535 (12 mm on an 800 m level-4 tile), y to its range / 65535,
    yaw to 2 pi / 65536, scale to its range / 65535.
    """
    x0, z0, x1, z1 = (float(v) for v in bounds_xz)
    if not (x1 > x0 and z1 > z0) or not np.all(np.isfinite([x0, z0, x1, z1])):
        raise ValueError(f"bounds_xz {bounds_xz!r} must be a finite (x0, z0, x1, z1) with x1 > x0, z1 > z0")
    pos = np.asarray(positions, np.float64).reshape(-1, 3)
    n = len(pos)
    rot = np.asarray(rotation, np.float64).reshape(n)
    sc = np.asarray(scale, np.float64).reshape(n)
    sp = np.asarray(species, np.int64).reshape(n)
    if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(rot)) and np.all(np.isfinite(sc))):
        raise ValueError("positions, rotation and scale must be finite")
    if n and (sp.min() < 0 or sp.max() >= min(len(layers), 256)):
        raise ValueError(f"species slots must be in [0, {len(layers)}), got [{sp.min()}, {sp.max()}]")
    side = np.array([x1 - x0, z1 - z0])
    rel = (pos[:, [0, 2]] - [x0, z0]) / side
    if n and (rel.min() < -1e-6 or rel.max() > 1 + 1e-6):
        raise ValueError(f"plants lie outside the tile {bounds_xz!r}")
    y_lo, y_hi = (float(pos[:, 1].min()), float(pos[:, 1].max())) if n else (0.0, 0.0)
    s_lo, s_hi = (float(sc.min()), float(sc.max())) if n else (1.0, 1.0)
    rec = np.zeros(n, PLANT_DTYPE)
    q = lambda v: np.round(np.clip(v, 0.0, 1.0) * 65535.0).astype(np.uint16)  # noqa: E731
    rec["x"], rec["z"] = q(rel[:, 0]), q(rel[:, 1])
    rec["y"] = q((pos[:, 1] - y_lo) / max(y_hi - y_lo, 1e-9))
    rec["yaw"] = np.round(np.mod(rot, 2 * np.pi) / (2 * np.pi) * 65536.0).astype(np.int64) % 65536
    rec["scale"] = q((sc - s_lo) / max(s_hi - s_lo, 1e-9))
    rec["species"] = sp
    header = {"format": PLANTS_FORMAT, "version": FORMAT_VERSION, "n_plants": n, "layers": list(layers),
              "bounds_xz": [x0, z0, x1, z1], "y": [y_lo, y_hi], "scale": [s_lo, s_hi], "meta": meta or {}}
    return npzio.dumps({"header": np.frombuffer(json.dumps(header, sort_keys=True).encode(), np.uint8),
                        "plants": rec.view(np.uint8)})


def decode_far_plants(data: bytes) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`encode_far_plants`: (header, positions (N, 3) float64, rotation (N,),
    scale (N,), species (N,) int64). ValueError for anything malformed."""
    try:
        z = npzio.loads(data)
        header = json.loads(bytes(z["header"]).decode())
        raw = z["plants"]
        if header.get("format") != PLANTS_FORMAT or header.get("version") != FORMAT_VERSION:
            raise ValueError(f"format {header.get('format')!r} version {header.get('version')!r}")
        if raw.size != PLANT_DTYPE.itemsize * int(header["n_plants"]):
            raise ValueError(f"{raw.size} bytes of plants, header says {header['n_plants']}")
        rec = raw.view(PLANT_DTYPE).reshape(-1)
        x0, z0, x1, z1 = (float(v) for v in header["bounds_xz"])
        y_lo, y_hi = (float(v) for v in header["y"])
        s_lo, s_hi = (float(v) for v in header["scale"])
        layers = list(header["layers"])
    except Exception as err:
        raise ValueError(f"not a cloudforest far-tile plant list: {err}") from err
    if len(rec) and int(rec["species"].max()) >= len(layers):
        raise ValueError(f"far-tile plant list names species slot {int(rec['species'].max())} of {len(layers)}")
    u = lambda v: v.astype(np.float64) / 65535.0  # noqa: E731
    pos = np.stack([x0 + u(rec["x"]) * (x1 - x0), y_lo + u(rec["y"]) * (y_hi - y_lo),
                    z0 + u(rec["z"]) * (z1 - z0)], 1)
    rot = rec["yaw"].astype(np.float64) * (2 * np.pi / 65536.0)
    return header, pos, rot, s_lo + u(rec["scale"]) * (s_hi - s_lo), rec["species"].astype(np.int64)


def is_plant_list(data: bytes) -> bool:
    """Whether a far-tile payload is a plant list (else merged vertices); ValueError if neither."""
    try:
        return json.loads(bytes(npzio.loads(data)["header"]).decode()).get("format") == PLANTS_FORMAT
    except Exception as err:
        raise ValueError(f"not a cloudforest far-tile payload: {err}") from err


def merge_far_plants(plants: tuple, clouds: list[BillboardCloud]) -> FarTile:
    """The far tile of a decoded plant list (:func:`decode_far_plants`) merged with ``clouds``
    (the coarse cloud of every species slot, which must be the list's layers)."""
    header, pos, rot, scale, species = plants
    if header["layers"] != [c.id for c in clouds]:
        raise ValueError("far-tile plant list merges other coarse clouds than the ones on hand")
    return merge_far_tile(clouds, pos, rot, scale, species, meta=header["meta"])


def decode_far_tile(data: bytes, clouds: list[BillboardCloud]) -> FarTile:
    """A far tile from either payload: merged vertices, or a plant list merged here with
    ``clouds`` (:func:`merge_far_plants`)."""
    if not is_plant_list(data):
        return FarTile.from_bytes(data)
    return merge_far_plants(decode_far_plants(data), clouds)
