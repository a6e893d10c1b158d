"""Read an OBJ, glTF or GLB file through trimesh and bake its scene graph into one :class:`PlantModel`."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from shared.plant.importer.errors import ModelImportError
from shared.plant.importer.hierarchy import recover_hierarchy
from shared.plant.importer.materials import _build_material, _mtl_texture_names
from shared.plant.model import LEAF, PlantModel

SUFFIXES = (".obj", ".gltf", ".glb")

# Rotations that take the file's up axis to +Y (proper rotations, det +1).
_UP = {
    "x": np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),  # (x,y,z) -> (-y, x, z)
    "y": np.eye(3),
    "z": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]),  # (x,y,z) -> (x, z, -y)
}


def _check_options(up, scale) -> float:
    """The scale as a float; ValueError naming a bad ``up`` or ``scale``."""
    if not isinstance(up, str) or up not in _UP:
        raise ValueError(f"up must be 'x', 'y' or 'z', got {up!r}")
    try:
        scale_f = float(scale)
    except (TypeError, ValueError):
        raise ValueError(f"scale must be a positive finite number, got {scale!r}") from None
    if not (np.isfinite(scale_f) and scale_f > 0):
        raise ValueError(f"scale must be a positive finite number, got {scale!r}")
    return scale_f


def _check_path(path) -> Path:
    path = Path(path)
    if not path.is_file():
        raise ModelImportError(f"{path}: no such file")
    if path.suffix.lower() not in SUFFIXES:
        raise ModelImportError(f"{path}: unsupported file type {path.suffix!r} (expected .obj, .gltf or .glb)")
    return path


def _load_scene(path: Path):
    import trimesh

    try:
        return trimesh.load(str(path), force="scene", process=False)
    except Exception as err:  # trimesh raises anything from KeyError to struct.error on bad input
        detail = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ModelImportError(f"{path}: not a readable {path.suffix.lstrip('.').upper()} mesh ({detail})") from None


def _world_mesh(geom, transform, rot: np.ndarray, scale: float, path: Path, gname):
    """One mesh placed by its node's ``transform`` (4, 4), then rotated Y up and scaled.

    Returns positions (V, 3), normals (V, 3) (zero where trimesh cannot shade),
    uvs (V, 2) (zero where the mesh has none) and faces (F, 3) into them.
    """
    v = np.asarray(geom.vertices, np.float64)
    f = np.asarray(geom.faces, np.int64)
    if f.min() < 0 or f.max() >= len(v):
        raise ModelImportError(f"{path}: mesh {gname!r} has faces that index missing vertices")
    if not np.isfinite(v).all():
        raise ModelImportError(f"{path}: mesh {gname!r} has non-finite vertex coordinates")
    try:
        n = np.asarray(geom.vertex_normals, np.float64)
    except Exception:  # degenerate geometry trimesh cannot shade
        n = np.zeros_like(v)
    if n.shape != v.shape:
        n = np.zeros_like(v)
    uv = getattr(geom.visual, "uv", None)
    uv = np.asarray(uv, np.float64) if uv is not None and len(uv) == len(v) else np.zeros((len(v), 2))
    linear = np.asarray(transform, np.float64)[:3, :3]
    to_world = rot @ linear
    positions = (v @ to_world.T + rot @ np.asarray(transform, np.float64)[:3, 3]) * scale
    normals = n @ (rot @ np.linalg.inv(linear).T).T if abs(np.linalg.det(linear)) > 1e-300 else n
    # A mirroring node turns triangles inside out; swap two corners back.
    faces = f[:, [0, 2, 1]] if np.linalg.det(linear) < 0 else f
    return positions, normals, uv, faces


def _scene_meshes(scene, path: Path, rot: np.ndarray, scale: float):
    """Every triangle mesh of the scene in world space, and the distinct materials they use.

    Returns (positions, normals, uvs, triangles, tri_material) as lists of
    per-mesh arrays, triangles already offset into the concatenated
    vertices; materials, a list of (trimesh material or None, visual); and
    users, per material the geometry and node names that use it.
    """
    import trimesh

    positions, normals, uvs, triangles, tri_material = [], [], [], [], []
    materials, users, keys = [], [], {}
    offset = 0
    for node in scene.graph.nodes_geometry:
        transform, gname = scene.graph[node]
        geom = scene.geometry.get(gname)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue  # point clouds, paths: nothing to render
        p, n, uv, f = _world_mesh(geom, transform, rot, scale, path, gname)
        positions.append(p)
        normals.append(n)
        uvs.append(uv)
        triangles.append(f + offset)
        offset += len(p)
        visual = geom.visual
        mat = getattr(visual, "material", None)
        key = id(mat) if mat is not None else ("colour", gname)
        if key not in keys:
            keys[key] = len(materials)
            materials.append((mat, visual))
            users.append([])
        # trimesh names an OBJ's only mesh after the file, which says nothing
        # about what the mesh is ("leafless_oak.obj" is not a leaf).
        users[keys[key]] += [name for name in (str(gname), str(node)) if name != path.name]
        tri_material.append(np.full(len(f), keys[key], np.int64))
    return (positions, normals, uvs, triangles, tri_material), materials, users


def _unit_normals(normals: np.ndarray) -> np.ndarray:
    """(V, 3) normals scaled to unit length; the ones trimesh could not shade
    (isolated vertices, degenerate faces) point up."""
    length = np.linalg.norm(normals, axis=1)
    return np.where(length[:, None] > 1e-12, normals / np.maximum(length, 1e-300)[:, None], [0.0, 1.0, 0.0])


def load_model(path, up: str = "y", scale: float = 1.0) -> PlantModel:
    """Import an OBJ, glTF or GLB plant as a :class:`PlantModel`.

    up: the file's up axis, "x", "y" or "z"; it is rotated onto +Y (a proper
    rotation: for "z", (x, y, z) -> (x, z, -y)).  scale multiplies positions
    (to get metres).  Scene-graph transforms are baked in; all meshes become
    one model with one :class:`Material` per file material, classified as
    LEAF (alpha-cut texture or a leaf-like name) or BARK.  The branch
    hierarchy is recovered from the geometry (:func:`recover_hierarchy`).
    UVs keep trimesh's convention: v up, texture row 0 is the image's top.

    Raises ModelImportError (a ValueError) naming the file when it is missing,
    not a mesh, has no triangles or is corrupt; ValueError for a bad ``up`` or
    ``scale``.  Warns TextureWarning when a texture is missing and a flat
    colour stands in.
    """
    scale_f = _check_options(up, scale)
    path = _check_path(path)
    scene = _load_scene(path)
    meshes, materials, users = _scene_meshes(scene, path, _UP[up], scale_f)
    positions, normals, uvs, triangles, tri_material = meshes
    if not triangles:
        raise ModelImportError(f"{path}: no triangles found (empty, not a mesh, or only points/lines)")
    if len(materials) > 256:
        raise ModelImportError(f"{path}: {len(materials)} materials, at most 256 are supported")
    positions = np.concatenate(positions)
    if not np.isfinite(positions).all():
        raise ModelImportError(f"{path}: transforms produce non-finite vertex coordinates")
    normals = _unit_normals(np.concatenate(normals))
    triangles = np.concatenate(triangles)
    tri_material = np.concatenate(tri_material)

    mtl_cache: dict = {}

    def mtl_names():
        if "names" not in mtl_cache:
            mtl_cache["names"] = _mtl_texture_names(path)
        return mtl_cache["names"]

    built = []
    # A loop, not a comprehension, and called from here: the warnings' stack
    # levels point at load_model's caller.
    for (mat, visual), names in zip(materials, users):
        built.append(_build_material(mat, visual, names, path, mtl_names))
    is_leaf = np.array([m.kind == LEAF for m in built])[tri_material]
    branch, parent, base, axis = recover_hierarchy(positions, triangles, is_leaf)
    return PlantModel.from_unordered(
        branch=branch, parent=parent, base=base, axis=axis,
        positions=positions, normals=normals, uvs=np.concatenate(uvs), triangles=triangles,
        material=tri_material, materials=built, name=path.stem,
        meta={"source": str(path), "up": up, "scale": scale_f, "importer": "trimesh"},
    )
