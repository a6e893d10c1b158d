"""Turn a file's materials into bark or leaf :class:`Material` s with RGBA textures."""
from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from shared.plant.importer.errors import TextureWarning
from shared.plant.model import BARK, KIND_NAMES, LEAF, Material

_LEAF_NAME = re.compile(r"leaf|leaves|foliage|needle|frond|blade|petal", re.IGNORECASE)
# A texture is an alpha-tested leaf card when this share of texels is cut away.
_LEAF_ALPHA_FRACTION = 0.1
_FALLBACK_RGB = {BARK: (110, 80, 50), LEAF: (70, 120, 45)}
_MATERIAL_LOOK = {  # kind -> Material keyword arguments
    BARK: dict(specular=0.15, shininess=16.0, translucency=0.0),
    LEAF: dict(specular=0.05, shininess=8.0, translucency=0.5),
}
# Colours that mean "no colour given": trimesh's default grey and the white
# that exporters write next to a texture (ez-tree writes Kd 1 1 1).
_NO_COLOUR = ((102, 102, 102), (255, 255, 255))


def _flat_texture(rgb) -> np.ndarray:
    """A 4x4 opaque RGBA texture of one colour."""
    tex = np.empty((4, 4, 4), np.uint8)
    tex[..., :3] = np.asarray(rgb, np.uint8)[:3]
    tex[..., 3] = 255
    return tex


def _to_rgba(image) -> np.ndarray:
    """PIL image -> (H, W, 4) uint8; palette transparency becomes alpha."""
    return np.array(image.convert("RGBA"), dtype=np.uint8)


def _strip_map_options(tokens) -> str:
    """The file name of an MTL ``map_*`` statement, without its options (``-bm 0.5`` ...)."""
    if isinstance(tokens, str):
        tokens = tokens.split()
    n_args = {"-blendu": 1, "-blendv": 1, "-bm": 1, "-boost": 1, "-cc": 1, "-clamp": 1, "-imfchan": 1,
              "-mm": 2, "-o": 3, "-s": 3, "-t": 3, "-texres": 1, "-type": 1}
    tokens, i = list(tokens), 0
    while i < len(tokens) and tokens[i].lower() in n_args:
        i += 1 + n_args[tokens[i].lower()]
    return " ".join(tokens[i:]).replace("\\", "/")


def _mtl_texture_names(path: Path) -> dict:
    """Material name -> map_Kd file name, read from the MTL files an OBJ names.

    Only used to word a warning: trimesh drops the name of a texture it cannot load.
    """
    names: dict = {}
    try:
        text = path.read_text(errors="replace")
        for lib in re.findall(r"^\s*mtllib\s+(.+?)\s*$", text, re.MULTILINE):
            current = None
            for line in (path.parent / lib).read_text(errors="replace").splitlines():
                parts = line.split()
                if len(parts) > 1 and parts[0] == "newmtl":
                    current = " ".join(parts[1:])
                elif len(parts) > 1 and parts[0].lower() == "map_kd" and current is not None:
                    names[current] = _strip_map_options(parts[1:])
    except OSError:
        pass
    return names


def _alpha_map(path: Path, mat, shape) -> np.ndarray | None:
    """The MTL ``map_d`` alpha mask of an OBJ material, resized to ``shape`` (H, W).

    trimesh keeps ``map_d`` only as a raw keyword; None when there is none, or
    when it is the colour texture itself (ez-tree's PNGs carry their alpha).
    """
    ref = getattr(mat, "kwargs", {}).get("map_d")
    if not ref:
        return None
    name = _strip_map_options(ref)
    image = getattr(mat, "image", None)
    if image is not None and image.info.get("file_path", "").replace("\\", "/") == name:
        return None
    from PIL import Image

    try:
        with Image.open(path.parent / name) as img:
            has_alpha = img.mode in ("RGBA", "LA", "PA") or "transparency" in img.info
            mask = img.convert("RGBA").getchannel("A") if has_alpha else img.convert("L")
            if mask.size != (shape[1], shape[0]):
                mask = mask.resize((shape[1], shape[0]), Image.BILINEAR)
            return np.asarray(mask, dtype=np.uint8)
    except Exception as err:  # any unreadable image: keep the colour texture's own alpha
        warnings.warn(f"{path}: alpha map {name!r} of material {getattr(mat, 'name', '')!r} could not be "
                      f"loaded ({err}); using the colour texture's alpha", TextureWarning, stacklevel=4)
        return None


def _material_colour(mat, visual):
    """The diffuse colour a material states, RGB uint8, or None."""
    from trimesh.visual.material import PBRMaterial

    colour = None
    if isinstance(mat, PBRMaterial):
        colour = mat.baseColorFactor
    elif mat is not None:
        colour = getattr(mat, "diffuse", None)
    elif visual is not None and getattr(visual, "defined", False):
        colour = visual.main_color
    if colour is None:
        return None
    colour = np.asarray(colour).ravel()[:3]
    if colour.dtype.kind == "f" and colour.max() <= 1.0:
        colour = colour * 255  # a factor in [0, 1] rather than trimesh's usual uint8
    rgb = tuple(int(c) for c in np.clip(np.round(colour), 0, 255))
    return None if rgb in _NO_COLOUR else rgb


def _build_material(mat, visual, names: list, path: Path, mtl_names) -> Material:
    """A :class:`Material` from a trimesh material (or a bare colour visual).

    names: geometry and node names that use the material, for the leaf test.
    mtl_names: callable returning material name -> referenced texture file (OBJ).
    """
    from trimesh.visual.material import PBRMaterial

    name = str(getattr(mat, "name", None) or (names[0] if names else "untextured"))
    image = mat.baseColorTexture if isinstance(mat, PBRMaterial) else getattr(mat, "image", None)
    texture, problem = None, None
    if image is not None:
        try:
            texture = _to_rgba(image)
        except Exception as err:  # a truncated or unsupported image file
            problem = f"its texture could not be decoded ({err})"
    elif mat is None:
        problem = "the mesh has no material" + (" (is its MTL file missing?)" if path.suffix.lower() == ".obj" else "")
    else:
        ref = mtl_names().get(name) if path.suffix.lower() == ".obj" else None
        problem = f"its texture {ref!r} could not be loaded" if ref else "it has no texture image"
    if texture is not None and isinstance(mat, PBRMaterial):
        if mat.baseColorFactor is not None:
            factor = np.asarray(mat.baseColorFactor, float).ravel()[:4]
            factor = factor / 255.0 if factor.max() > 1.0 else factor
            # trimesh writes its default grey as the factor of any untinted
            # material it exports; multiplying that in would darken the texture.
            if tuple(int(round(c * 255)) for c in factor[:3]) not in _NO_COLOUR:
                texture = np.clip(np.round(texture * factor[None, None, : texture.shape[2]]), 0, 255).astype(np.uint8)
        if str(getattr(mat, "alphaMode", None) or "").upper() == "OPAQUE":
            texture[..., 3] = 255  # glTF ignores alpha in opaque mode (it often holds something else)
    if texture is not None:
        mask = _alpha_map(path, mat, texture.shape[:2])
        if mask is not None:
            texture[..., 3] = mask

    by_alpha = texture is not None and float((texture[..., 3] < 128).mean()) >= _LEAF_ALPHA_FRACTION
    by_name = any(_LEAF_NAME.search(n) for n in [name, *names] if n)
    kind = LEAF if by_alpha or by_name else BARK
    if texture is None:
        rgb = _material_colour(mat, visual) or _FALLBACK_RGB[kind]
        warnings.warn(f"{path}: material {name!r}: {problem}; using a flat {KIND_NAMES[kind]} colour {rgb}",
                      TextureWarning, stacklevel=3)
        texture = _flat_texture(rgb)
    return Material(name=name, kind=kind, texture=texture, **_MATERIAL_LOOK[kind])
