"""A plant model's arrays packed for the wire: 16-bit vertices, delta-coded indices, WebP textures.

A near plant is seen from a few metres at most, and its float32 vertices are
mostly entropy to deflate. Quantised in the model's bounds to 16 bits an axis,
a position moves by at most 1/131070 of the plant's extent (0.1 mm on a 15 m
oak); a normal as a 16-bit octahedral pair turns by under 0.01 degrees; a uv
moves by 1/131070 of the uv range. Triangles index vertices made just before
them, so the differences of the flat index list are small and deflate to a
twelfth. Textures go as lossless WebP (``exact``: the colour under a leaf's
transparent texels is kept too): every texel as it was. Everything else (the
branch hierarchy, materials) travels as the exact file has it.
"""
from __future__ import annotations

import io

import numpy as np
from PIL import Image

Q = 65535  # the largest 16-bit code
MESH_ARRAYS = ("positions", "normals", "uvs", "triangles")  # a model's arrays that this codec packs

#: what each encoded array of :func:`encode_mesh` holds: name -> (dtype, trailing shape); bounds hold 2 rows
LAYOUT = {"positions.q": ("<u2", (3,)), "positions.bounds": ("<f4", (3,)), "normals.oct": ("<u2", (2,)),
          "uvs.q": ("<u2", (2,)), "uvs.bounds": ("<f4", (2,)), "triangles.delta": ("<i4", ())}


def _quantise(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, C) float -> (N, C) uint16 codes and (2, C) float32 bounds."""
    lo, hi = (x.min(0), x.max(0)) if len(x) else (np.zeros(x.shape[1]), np.zeros(x.shape[1]))
    bounds = np.stack([lo, hi]).astype("<f4")
    ext = bounds[1].astype(np.float64) - bounds[0]
    q = np.round((x - bounds[0]) / np.where(ext > 0, ext, 1.0) * Q)
    return np.clip(q, 0, Q).astype("<u2"), bounds


def _dequantise(q: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    lo, hi = bounds.astype(np.float64)
    return (lo + q.astype(np.float64) * ((hi - lo) / Q)).astype(np.float32)


def oct_encode(n: np.ndarray) -> np.ndarray:
    """(N, 3) unit vectors -> (N, 2) uint16 octahedral codes (Y up: the upper half folds inward)."""
    n = np.asarray(n, np.float64)
    n = n / np.maximum(np.abs(n).sum(1, keepdims=True), 1e-30)
    p = n[:, [0, 2]].copy()
    low = n[:, 1] < 0
    p[low] = (1.0 - np.abs(p[low][:, ::-1])) * np.where(p[low] >= 0, 1.0, -1.0)
    return np.round((np.clip(p, -1, 1) * 0.5 + 0.5) * Q).astype("<u2")


def oct_decode(code: np.ndarray) -> np.ndarray:
    """Inverse of :func:`oct_encode`: (N, 2) uint16 -> (N, 3) float32 unit vectors."""
    p = code.astype(np.float64) / Q * 2.0 - 1.0
    y = 1.0 - np.abs(p).sum(1)
    low = y < 0
    p[low] = (1.0 - np.abs(p[low][:, ::-1])) * np.where(p[low] >= 0, 1.0, -1.0)
    n = np.stack([p[:, 0], y, p[:, 1]], 1)
    return (n / np.linalg.norm(n, axis=1, keepdims=True)).astype(np.float32)


def encode_texture(tex: np.ndarray) -> np.ndarray:
    """(H, W, 4) uint8 -> the bytes of a lossless WebP, as a uint8 array."""
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(tex), "RGBA").save(buf, "WEBP", lossless=True, exact=True, quality=80,
                                                            method=6)
    return np.frombuffer(buf.getvalue(), np.uint8)


def decode_texture(data: np.ndarray) -> np.ndarray:
    """Inverse of :func:`encode_texture`; ValueError for anything but a WebP."""
    try:
        with Image.open(io.BytesIO(np.asarray(data, np.uint8).tobytes())) as im:
            if im.format != "WEBP":
                raise ValueError(f"texture is {im.format}, expected WEBP")
            return np.asarray(im.convert("RGBA"))
    except ValueError:
        raise
    except Exception as err:  # PIL's own errors for a truncated or foreign image
        raise ValueError(f"corrupt texture image: {type(err).__name__}: {err}") from err


def encode_mesh(positions: np.ndarray, normals: np.ndarray, uvs: np.ndarray,
                triangles: np.ndarray) -> dict[str, np.ndarray]:
    """positions (V, 3), normals (V, 3), uvs (V, 2) float and triangles (T, 3) int -> the arrays of :data:`LAYOUT`."""
    pos_q, pos_b = _quantise(np.asarray(positions, np.float64))
    uv_q, uv_b = _quantise(np.asarray(uvs, np.float64))
    flat = np.asarray(triangles, np.int64).ravel()
    return {"positions.q": pos_q, "positions.bounds": pos_b, "normals.oct": oct_encode(normals),
            "uvs.q": uv_q, "uvs.bounds": uv_b, "triangles.delta": np.diff(flat, prepend=0).astype("<i4")}


def decode_mesh(arrays) -> dict[str, np.ndarray]:
    """Inverse of :func:`encode_mesh` (``arrays``: a mapping holding :data:`LAYOUT`'s names): positions,
    normals, uvs (float32) and triangles (uint32). ValueError naming the first array that is malformed."""
    a = {}
    for name, (dtype, tail) in LAYOUT.items():
        try:
            v = np.asarray(arrays[name])
        except KeyError:
            raise ValueError(f"compact plant file lacks {name!r}") from None
        if v.dtype != np.dtype(dtype) or v.shape[1:] != tail or (name.endswith("bounds") and len(v) != 2):
            raise ValueError(f"{name} is {v.dtype} {v.shape}, expected {np.dtype(dtype)} "
                             f"({2 if name.endswith('bounds') else 'N'}, {', '.join(map(str, tail))})")
        a[name] = v
    n = len(a["positions.q"])
    if len(a["normals.oct"]) != n or len(a["uvs.q"]) != n:
        raise ValueError(f"normals ({len(a['normals.oct'])}) and uvs ({len(a['uvs.q'])}) must match "
                         f"positions ({n})")
    if not (np.isfinite(a["positions.bounds"]).all() and np.isfinite(a["uvs.bounds"]).all()):
        raise ValueError("compact plant file's bounds are not finite")
    if len(a["triangles.delta"]) % 3:
        raise ValueError(f"triangles.delta holds {len(a['triangles.delta'])} indices, not a multiple of 3")
    flat = np.cumsum(a["triangles.delta"], dtype=np.int64)
    if len(flat) and (flat.min() < 0 or flat.max() >= n):
        raise ValueError(f"triangles index vertices {int(flat.min())}..{int(flat.max())}, outside 0..{n - 1}")
    return {"positions": _dequantise(a["positions.q"], a["positions.bounds"]),
            "normals": oct_decode(a["normals.oct"]),
            "uvs": _dequantise(a["uvs.q"], a["uvs.bounds"]),
            "triangles": flat.astype(np.uint32).reshape(-1, 3)}
