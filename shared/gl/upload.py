"""Helpers every pass uses: uniform upload and texture upload."""
from __future__ import annotations

import moderngl
import numpy as np

from shared.gl.context import is_software
from shared.gl.mipmaps import mip_chain


def set_uniforms(prog: moderngl.Program, values: dict) -> None:
    """Write uniforms by name; names the compiler optimised away are skipped."""
    for name, value in values.items():
        if name not in prog:
            continue
        u = prog[name]
        if isinstance(value, np.ndarray) and value.shape == (4, 4):
            # numpy is row-major, GLSL mat4 column-major.
            u.write(np.ascontiguousarray(value.T, dtype="f4").tobytes())
        elif isinstance(value, bool):
            u.value = int(value)
        elif isinstance(value, np.ndarray):
            u.value = tuple(float(x) for x in value.ravel())
        else:
            u.value = value


def default_anisotropy(ctx: moderngl.Context) -> float:
    """8x on a GPU; 1x on llvmpipe, whose software anisotropic filter made a
    grazing-angle view of a tree 200x slower (120 s instead of 0.1 s at 320 px)."""
    return 1.0 if is_software(ctx) else min(8.0, ctx.max_anisotropy)


GL_SRGB8_ALPHA8 = 0x8C43


def upload_texture(ctx: moderngl.Context, rgba: np.ndarray, repeat: bool = True, mipmaps: bool = True,
                   anisotropy: float | None = None, alpha_cutoff: float | None = None,
                   alpha_max: int = 255, srgb: bool = False) -> moderngl.Texture:
    """An RGBA8 texture from an (H, W, 4) uint8 image whose row 0 is the image top.

    ``srgb``: the colour is sRGB-encoded albedo; the sampler decodes it to linear (cheaper
    on llvmpipe than a pow per fragment, and mips average in linear light).

    Rows are flipped so that uv (0, 0) is the image's bottom-left corner, the
    OBJ convention that trimesh and the generator use. With ``alpha_cutoff``
    the mip levels keep the alpha-test coverage of level 0 (power-of-two sizes).
    """
    img = np.asarray(rgba)
    if img.ndim != 3 or img.shape[2] != 4 or img.dtype != np.uint8:
        raise ValueError(f"texture must be (H, W, 4) uint8, got {img.shape} {img.dtype}")
    tex = ctx.texture((img.shape[1], img.shape[0]), 4, np.ascontiguousarray(img[::-1]).tobytes(),
                      internal_format=GL_SRGB8_ALPHA8 if srgb else None)
    tex.repeat_x = tex.repeat_y = repeat
    if mipmaps:
        tex.build_mipmaps()
        pow2 = not (img.shape[0] & (img.shape[0] - 1) or img.shape[1] & (img.shape[1] - 1))
        if alpha_cutoff is not None and pow2:
            for level, data in enumerate(mip_chain(img[::-1], alpha_cutoff, alpha_max)[1:], start=1):
                tex.write(np.ascontiguousarray(data).tobytes(), level=level)
        tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        tex.anisotropy = min(default_anisotropy(ctx) if anisotropy is None else anisotropy, ctx.max_anisotropy)
    else:
        tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
    return tex
