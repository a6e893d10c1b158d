"""The plant model: numpy arrays of a triangle mesh with a branch hierarchy.

Triangles are stored in hierarchical order (paper, sec. 2: "all triangles that
belong to one branch including its sub-branches are stored subsequently").
Branch ids are numbered in depth-first pre-order, so the sub-tree of branch
``b`` is the id range ``[b, subtree_end[b])`` and, since triangles are sorted
by branch id, its triangles are one contiguous index range too.

The model holds no GL handles; renderers upload it themselves.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from shared.plant.mesh_codec import MESH_ARRAYS, decode_mesh, decode_texture, encode_mesh, encode_texture
from shared.wire import npzio

BARK = 0
LEAF = 1
KIND_NAMES = {BARK: "bark", LEAF: "leaf"}
FORMAT_VERSION = 1
COMPACT_VERSION = 2  # the same model, its mesh and textures packed by shared.plant.mesh_codec


@dataclass(frozen=True, eq=False)
class Material:
    """A surface: its kind (BARK or LEAF) and its RGBA texture.

    For leaves the texture's alpha is the leaf shape; for bark it is 255.
    ``translucency`` scales the light that passes through a leaf lit from behind.
    """

    name: str
    kind: int
    texture: np.ndarray  # (H, W, 4) uint8
    specular: float = 0.0
    shininess: float = 16.0
    translucency: float = 0.0

    def __post_init__(self):
        if self.kind not in KIND_NAMES:
            raise ValueError(f"material kind {self.kind!r} must be BARK (0) or LEAF (1)")
        tex = np.asarray(self.texture)
        if tex.ndim != 3 or tex.shape[2] != 4 or tex.dtype != np.uint8:
            raise ValueError(f"material {self.name!r} texture must be (H, W, 4) uint8, got {tex.shape} {tex.dtype}")

    @property
    def is_leaf(self) -> bool:
        return self.kind == LEAF


def _as(name: str, value, dtype, shape_tail: tuple) -> np.ndarray:
    arr = np.ascontiguousarray(value, dtype=dtype)
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        raise ValueError(f"{name} must have shape (N, {', '.join(map(str, shape_tail))}), got {arr.shape}")
    return arr


def subtree_ends(parent: np.ndarray) -> np.ndarray:
    """Exclusive end id of each branch's sub-tree, for pre-order ids.

    parent : (B,) int, parent[b] < b, -1 for roots.
    Returns (B,) int64.
    """
    n = len(parent)
    end = np.arange(1, n + 1, dtype=np.int64)
    # Children have larger ids than parents, so one reverse sweep propagates ends up.
    for b in range(n - 1, -1, -1):
        p = parent[b]
        if p >= 0 and end[b] > end[p]:
            end[p] = end[b]
    return end


@dataclass(eq=False)
class PlantModel:
    """A plant as arrays. Shapes: V vertices, T triangles, B branches.

    positions (V, 3) float32, metres, Y up
    normals   (V, 3) float32, unit
    uvs       (V, 2) float32
    triangles (T, 3) uint32, indices into the vertex arrays
    material  (T,)   uint8, index into ``materials``
    branch    (T,)   int32, owning branch; non-decreasing (hierarchical order)
    parent    (B,)   int32, parent branch, -1 for a root; parent[b] < b
    level     (B,)   uint8, 0 = trunk
    base      (B, 3) float32, where the branch starts
    axis      (B, 3) float32, unit direction of the branch
    """

    positions: np.ndarray
    normals: np.ndarray
    uvs: np.ndarray
    triangles: np.ndarray
    material: np.ndarray
    branch: np.ndarray
    parent: np.ndarray
    level: np.ndarray
    base: np.ndarray
    axis: np.ndarray
    materials: tuple[Material, ...]
    name: str = "plant"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        self.positions = _as("positions", self.positions, np.float32, (3,))
        v = len(self.positions)
        self.normals = _as("normals", self.normals, np.float32, (3,))
        self.uvs = _as("uvs", self.uvs, np.float32, (2,))
        if len(self.normals) != v or len(self.uvs) != v:
            raise ValueError(f"normals ({len(self.normals)}) and uvs ({len(self.uvs)}) must match positions ({v})")
        self.triangles = _as("triangles", self.triangles, np.uint32, (3,))
        t = len(self.triangles)
        if t and self.triangles.max() >= v:
            raise ValueError(f"triangles index vertex {int(self.triangles.max())} but there are {v} vertices")
        self.material = _as("material", self.material, np.uint8, ())
        self.branch = _as("branch", self.branch, np.int32, ())
        if len(self.material) != t or len(self.branch) != t:
            raise ValueError(f"material ({len(self.material)}) and branch ({len(self.branch)}) must match triangles ({t})")
        self.materials = tuple(self.materials)
        if t and self.material.max() >= len(self.materials):
            raise ValueError(f"material index {int(self.material.max())} but {len(self.materials)} materials")
        self.parent = _as("parent", self.parent, np.int32, ())
        nb = len(self.parent)
        self.level = _as("level", self.level, np.uint8, ())
        self.base = _as("base", self.base, np.float32, (3,))
        self.axis = _as("axis", self.axis, np.float32, (3,))
        if not (len(self.level) == len(self.base) == len(self.axis) == nb):
            raise ValueError("parent, level, base and axis must have one row per branch")
        ids = np.arange(nb)
        if np.any(self.parent >= ids) or np.any(self.parent < -1):
            raise ValueError("parent[b] must be -1 or smaller than b (pre-order branch ids)")
        has_parent = self.parent >= 0
        if np.any(self.level[has_parent] != self.level[self.parent[has_parent]] + 1) or np.any(self.level[~has_parent] != 0):
            raise ValueError("level must be 0 for roots and parent's level + 1 otherwise")
        if t:
            if self.branch.min() < 0 or self.branch.max() >= nb:
                raise ValueError(f"branch ids must be in [0, {nb}), got [{self.branch.min()}, {self.branch.max()}]")
            if np.any(np.diff(self.branch) < 0):
                raise ValueError("triangles must be sorted by branch id (hierarchical order)")
        self._subtree_end = subtree_ends(self.parent)
        # Pre-order means every branch inside [b, end) descends from b.
        for b in range(nb):
            kids = self.parent[b + 1:self._subtree_end[b]]
            if np.any(kids < b):
                raise ValueError(f"branch ids are not in pre-order: sub-tree of {b} is not contiguous")

    # ---- counts -------------------------------------------------------------
    @property
    def n_triangles(self) -> int:
        return len(self.triangles)

    @property
    def n_branches(self) -> int:
        return len(self.parent)

    @property
    def leaf_mask(self) -> np.ndarray:
        """(T,) bool, True for leaf triangles."""
        kinds = np.array([m.kind for m in self.materials], dtype=np.uint8)
        return kinds[self.material] == LEAF if self.n_triangles else np.zeros(0, bool)

    def counts(self) -> dict:
        leaf = self.leaf_mask
        by_level = np.bincount(self.level, minlength=1) if self.n_branches else np.zeros(0, int)
        return {
            "triangles": self.n_triangles,
            "bark_triangles": int((~leaf).sum()),
            "leaf_triangles": int(leaf.sum()),
            "vertices": len(self.positions),
            "branches": self.n_branches,
            "branches_by_level": [int(c) for c in by_level],
        }

    # ---- hierarchy -------------------------------------------------------------
    @property
    def subtree_end(self) -> np.ndarray:
        """(B,) exclusive end of each branch's sub-tree in branch ids."""
        return self._subtree_end

    def children(self, b: int) -> np.ndarray:
        return np.flatnonzero(self.parent == b)

    def branch_range(self, b: int, subtree: bool = True) -> tuple[int, int]:
        """Triangle index range ``[start, stop)`` of branch ``b`` (with its sub-tree)."""
        if not 0 <= b < self.n_branches:
            raise ValueError(f"branch {b} out of range [0, {self.n_branches})")
        stop_id = self._subtree_end[b] if subtree else b + 1
        start = int(np.searchsorted(self.branch, b, side="left"))
        stop = int(np.searchsorted(self.branch, stop_id, side="left"))
        return start, stop

    def bounds(self) -> np.ndarray:
        """(2, 3) min and max corner."""
        return np.stack([self.positions.min(0), self.positions.max(0)])

    # ---- persistence ----------------------------------------------------------
    _ARRAYS = ("positions", "normals", "uvs", "triangles", "material", "branch", "parent", "level", "base", "axis")

    def _payload(self) -> dict:
        header = {
            "format": "cloudforest.plant",
            "version": FORMAT_VERSION,
            "name": self.name,
            "meta": self.meta,
            "materials": [
                {"name": m.name, "kind": m.kind, "specular": m.specular, "shininess": m.shininess, "translucency": m.translucency}
                for m in self.materials
            ],
        }
        data = {k: getattr(self, k) for k in self._ARRAYS}
        for i, m in enumerate(self.materials):
            data[f"texture_{i}"] = np.ascontiguousarray(m.texture)
        data["header"] = np.frombuffer(json.dumps(header, sort_keys=True).encode(), dtype=np.uint8)
        return data

    def content_hash(self) -> str:
        """SHA-256 of everything that defines the model (hex)."""
        h = hashlib.sha256()
        for key, arr in sorted(self._payload().items()):
            h.update(key.encode())
            h.update(str(arr.dtype).encode() + str(arr.shape).encode())
            h.update(np.ascontiguousarray(arr).tobytes())
        return h.hexdigest()

    def to_bytes(self, compact: bool = False) -> bytes:
        """The model as one .npz: every array exact, or with ``compact`` its mesh quantised and
        its textures lossless WebP (:mod:`shared.plant.mesh_codec`; a third of the bytes)."""
        data = self._payload()
        if not compact:
            return npzio.dumps(data)
        header = json.loads(bytes(data.pop("header")).decode())
        header["version"] = COMPACT_VERSION
        for k in MESH_ARRAYS:
            del data[k]
        for i in range(len(self.materials)):
            data[f"texture_{i}.webp"] = encode_texture(data.pop(f"texture_{i}"))
        data.update(encode_mesh(self.positions, self.normals, self.uvs, self.triangles))
        data["header"] = np.frombuffer(json.dumps(header, sort_keys=True).encode(), dtype=np.uint8)
        return npzio.dumps(data)

    def save(self, path: str | Path) -> Path:
        """Write one ``.npz`` file atomically (temp file + rename)."""
        return npzio.write_atomic(path, self.to_bytes())

    @classmethod
    def from_bytes(cls, data: bytes) -> "PlantModel":
        try:
            z = npzio.loads(data)
            header = json.loads(bytes(z["header"]).decode())
        except Exception as err:
            raise ValueError(f"not a cloudforest plant file: {err}") from err
        if header.get("format") != "cloudforest.plant":
            raise ValueError(f"not a cloudforest plant file (format={header.get('format')!r})")
        version = header.get("version")
        if version not in (FORMAT_VERSION, COMPACT_VERSION):
            raise ValueError(f"plant file version {version} is not supported "
                             f"(expected {FORMAT_VERSION}, or {COMPACT_VERSION}: compact)")
        try:
            if version == COMPACT_VERSION:
                arrays = {**{k: z[k] for k in cls._ARRAYS if k not in MESH_ARRAYS}, **decode_mesh(z)}
                textures = [decode_texture(z[f"texture_{i}.webp"]) for i in range(len(header["materials"]))]
            else:
                arrays = {k: z[k] for k in cls._ARRAYS}
                textures = [z[f"texture_{i}"] for i in range(len(header["materials"]))]
            materials = tuple(Material(texture=t, **m) for t, m in zip(textures, header["materials"]))
            return cls(**arrays, materials=materials, name=header["name"], meta=header["meta"])
        except ValueError as err:
            raise ValueError(f"corrupt cloudforest plant file: {err}") from err
        except (KeyError, TypeError) as err:
            raise ValueError(f"corrupt cloudforest plant file: missing or malformed {err}") from err

    @classmethod
    def load(cls, path: str | Path) -> "PlantModel":
        return cls.from_bytes(Path(path).read_bytes())

    # ---- construction from unordered parts ---------------------------------------
    @classmethod
    def from_unordered(cls, *, branch: np.ndarray, parent: np.ndarray, base: np.ndarray, axis: np.ndarray, **kw) -> "PlantModel":
        """Build a model from branches in any order: renumber them in pre-order and
        sort the triangles hierarchically (stable, so order within a branch is kept).

        branch (T,) int and parent (B,) int use the caller's ids; parent -1 is a root.
        """
        parent = np.asarray(parent, dtype=np.int64)
        nb = len(parent)
        if np.any((parent < -1) | (parent >= nb)):
            raise ValueError(f"parent ids must be in [-1, {nb})")
        children: list[list[int]] = [[] for _ in range(nb)]
        roots = []
        for b, p in enumerate(parent):
            (roots if p < 0 else children[p]).append(b)
        order, depth = [], []
        stack = [(r, 0) for r in reversed(roots)]
        while stack:
            b, d = stack.pop()
            order.append(b)
            depth.append(d)
            stack.extend((c, d + 1) for c in reversed(children[b]))
        if len(order) != nb:
            raise ValueError("branch parents contain a cycle")
        order = np.asarray(order, dtype=np.int64)
        new_id = np.empty(nb, dtype=np.int64)
        new_id[order] = np.arange(nb)
        new_parent = np.where(parent[order] >= 0, new_id[np.maximum(parent[order], 0)], -1)
        tri_branch = new_id[np.asarray(branch, dtype=np.int64)]
        perm = np.argsort(tri_branch, kind="stable")
        kw["triangles"] = np.asarray(kw["triangles"])[perm]
        kw["material"] = np.asarray(kw["material"])[perm]
        return cls(
            branch=tri_branch[perm],
            parent=new_parent,
            level=np.asarray(depth),
            base=np.asarray(base)[order],
            axis=np.asarray(axis)[order],
            **kw,
        )
