"""Compact atlases for the wire: colour as lossy (or lossless) WebP, alpha as a coverage mask.

An atlas's alpha is either the dither of its coverage (:mod:`shared.cloud.dither`),
a 0/255 flag, or a general plane. The first two travel as one bit per texel and
are rebuilt exactly; only a general plane is sent whole (lossless PNG). The RGB
goes through lossy WebP, whose 4:2:0 chroma and block transform cost little on
foliage seen at a distance, and the texels outside coverage are already dilated
(smooth), so they cost almost nothing. A normal atlas, flat per leaf, goes as lossless
WebP instead: exact, and smaller than lossy grey planes.

Encoding is deterministic for one libwebp version: the same atlas gives the same
bytes, as content-addressed assets need.
"""
from __future__ import annotations

import io

import numpy as np
from PIL import Image

from shared.cloud.dither import dither_alpha

ALPHA_MODES = ("dither", "binary", "plane")
CODECS = ("webp", "webp-planes", "webp-lossless")
MAX_SIDE = 16383  # WebP's largest image side


def _alpha_mode(alpha: np.ndarray) -> str:
    mask = alpha > 0
    if np.array_equal(alpha, dither_alpha(mask)):
        return "dither"
    if np.all((alpha == 0) | (alpha == 255)):
        return "binary"
    return "plane"


def _webp(rgb: np.ndarray, quality: int, lossless: bool = False) -> bytes:
    buf = io.BytesIO()
    # lossless: method 6 (the slowest search) takes 0.2 s a 1024^2 normal atlas, a third fewer bytes than 4
    Image.fromarray(np.ascontiguousarray(rgb), "RGB").save(buf, "WEBP", quality=quality, lossless=lossless,
                                                           method=6 if lossless else 4)
    return buf.getvalue()


def encode_atlas(img: np.ndarray, quality: int, planes: bool = False,
                 lossless: bool = False) -> tuple[dict, dict[str, np.ndarray]]:
    """(H, W, 4) uint8 atlas -> (entry, arrays): a JSON-able description and the
    byte arrays to store beside it (``rgb``: WebP, ``alpha``: packed mask or PNG).

    ``quality`` is WebP's 1..100 (100: least loss; still lossy). ``planes`` sends R, G
    and B as three grey WebPs: WebP keeps chroma at half resolution, which turns a
    normal map's directions by 2 to 11 degrees on average; as luma they stay within
    0.6 to 1.9 degrees, for about twice the bytes. ``lossless`` sends the RGB exactly
    (``quality`` is then libwebp's effort); a cloud's normal atlas, flat per leaf, takes a
    third of the bytes of lossy planes so.
    """
    img = np.asarray(img)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 4:
        raise ValueError(f"atlas must be (H, W, 4) uint8, got {img.dtype} {img.shape}")
    if isinstance(quality, bool) or not isinstance(quality, int) or not 1 <= quality <= 100:
        raise ValueError(f"quality {quality!r} must be an int in 1..100")
    h, w = img.shape[:2]
    if max(h, w) > MAX_SIDE:
        raise ValueError(f"atlas {w}x{h} exceeds WebP's {MAX_SIDE} texels per side")
    if planes and lossless:
        raise ValueError("an atlas is sent as lossy grey planes or lossless, not both")
    if lossless:
        rgb = np.frombuffer(_webp(img[..., :3], quality, lossless=True), np.uint8)
    elif planes:
        parts = [_webp(np.repeat(img[..., c:c + 1], 3, axis=2), quality) for c in range(3)]
        rgb = np.frombuffer(np.array([len(p) for p in parts], "<u4").tobytes() + b"".join(parts), np.uint8)
    else:
        rgb = np.frombuffer(_webp(img[..., :3], quality), np.uint8)
    alpha = img[..., 3]
    mode = _alpha_mode(alpha)
    if mode == "plane":
        abuf = io.BytesIO()
        Image.fromarray(np.ascontiguousarray(alpha), "L").save(abuf, "PNG", optimize=False)
        packed = abuf.getvalue()
    else:
        packed = np.packbits(alpha > 0).tobytes()
    codec = "webp-lossless" if lossless else "webp-planes" if planes else "webp"
    entry = {"codec": codec, "shape": [h, w], "quality": quality, "alpha": mode}
    return entry, {"rgb": rgb, "alpha": np.frombuffer(packed, np.uint8)}


def _unwebp(data: bytes, w: int, h: int) -> np.ndarray:
    with Image.open(io.BytesIO(data)) as im:
        if im.format != "WEBP" or im.size != (w, h):
            raise ValueError(f"colour image is {im.format} {im.size}, expected WEBP {(w, h)}")
        return np.asarray(im.convert("RGB"))


def decode_atlas(entry: dict, rgb: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Inverse of :func:`encode_atlas`: the (H, W, 4) uint8 atlas (its alpha exact,
    its RGB as WebP left it). ValueError for anything malformed."""
    try:
        h, w = (int(v) for v in entry["shape"])
        mode = entry["alpha"]
        codec = entry.get("codec")
        if codec not in CODECS or mode not in ALPHA_MODES or not (1 <= h <= MAX_SIDE
                                                                                 and 1 <= w <= MAX_SIDE):
            raise ValueError(f"unknown atlas entry {entry!r}")
        data = np.asarray(rgb, np.uint8).tobytes()
        out = np.empty((h, w, 4), np.uint8)
        if codec != "webp-planes":
            out[..., :3] = _unwebp(data, w, h)
        else:
            sizes = np.frombuffer(data[:12], "<u4").astype(np.int64)
            if len(sizes) != 3 or 12 + sizes.sum() != len(data):
                raise ValueError(f"colour planes hold {len(data)} bytes, not 12 + {list(sizes)}")
            ends = 12 + np.cumsum(sizes)
            for c in range(3):
                out[..., c] = _unwebp(data[ends[c] - sizes[c]:ends[c]], w, h)[..., 0]
        raw = np.asarray(alpha, np.uint8).tobytes()
        if mode == "plane":
            with Image.open(io.BytesIO(raw)) as im:
                if im.size != (w, h):
                    raise ValueError(f"alpha plane is {im.size}, expected {(w, h)}")
                out[..., 3] = np.asarray(im.convert("L"))
        else:
            if len(raw) != (h * w + 7) // 8:
                raise ValueError(f"alpha mask holds {len(raw)} bytes, expected {(h * w + 7) // 8}")
            mask = np.unpackbits(np.frombuffer(raw, np.uint8), count=h * w).reshape(h, w).astype(bool)
            out[..., 3] = dither_alpha(mask) if mode == "dither" else np.where(mask, 255, 0)
    except ValueError:
        raise
    except Exception as err:  # PIL's own errors for a truncated or foreign image
        raise ValueError(f"corrupt atlas image: {type(err).__name__}: {err}") from err
    return out
