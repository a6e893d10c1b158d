"""Compact atlases: WebP colour, alpha rebuilt exactly from one bit a texel."""
import numpy as np
import pytest

from shared.cloud.atlas_codec import decode_atlas, encode_atlas
from shared.cloud.dither import dither_alpha


def blob_atlas(size=128, seed=0):
    """Leaf-like atlas: smooth colour, a blobby coverage mask, dilated colour outside."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size] / size
    mask = (np.sin(9 * x) * np.cos(7 * y) + 0.3 * rng.standard_normal((size, size))) > 0.1
    rgb = np.stack([40 + 60 * x, 120 + 80 * y, 30 + 40 * x * y], -1).astype(np.uint8)
    return rgb, mask


def normals_atlas(size=128, seed=1):
    """Unit normals varying texel to texel (foliage), as uint8 n * 0.5 + 0.5."""
    rng = np.random.default_rng(seed)
    n = rng.standard_normal((size // 4, size // 4, 3)) + [0, 0, 2.0]
    n = np.repeat(np.repeat(n, 4, 0), 4, 1)
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    return np.round((n * 0.5 + 0.5) * 255).astype(np.uint8)


def angle(a, b):
    u = a.astype(float) / 127.5 - 1
    v = b.astype(float) / 127.5 - 1
    u /= np.linalg.norm(u, axis=2, keepdims=True)
    v /= np.linalg.norm(v, axis=2, keepdims=True)
    return np.degrees(np.arccos(np.clip((u * v).sum(2), -1, 1)))


@pytest.mark.parametrize("mode", ["dither", "binary", "plane"])
def test_alpha_is_exact_and_colour_close(mode):
    rgb, mask = blob_atlas()
    alpha = {"dither": dither_alpha(mask), "binary": np.where(mask, 255, 0).astype(np.uint8),
             "plane": (mask * np.linspace(1, 250, 128)[None]).astype(np.uint8)}[mode]
    img = np.dstack([rgb, alpha])
    entry, parts = encode_atlas(img, quality=85)
    assert entry["alpha"] == mode
    back = decode_atlas(entry, **parts)
    np.testing.assert_array_equal(back[..., 3], alpha)
    assert np.abs(back[..., :3].astype(int) - rgb).mean() < 3.0
    raw = img.nbytes
    assert sum(p.nbytes for p in parts.values()) < raw / (8 if mode != "plane" else 3)


def test_same_atlas_same_bytes():
    rgb, mask = blob_atlas()
    img = np.dstack([rgb, dither_alpha(mask)])
    a, b = encode_atlas(img, 80)[1], encode_atlas(img.copy(), 80)[1]
    assert all(a[k].tobytes() == b[k].tobytes() for k in a)


def test_planes_keep_normal_directions_that_rgb_webp_turns():
    n = normals_atlas()
    img = np.dstack([n, np.full(n.shape[:2], 255, np.uint8)])
    plain = decode_atlas(*encode_atlas(img, 80)[:1], **encode_atlas(img, 80)[1])
    e, parts = encode_atlas(img, 80, planes=True)
    assert e["codec"] == "webp-planes"
    planes = decode_atlas(e, **parts)
    assert angle(planes[..., :3], n).mean() < 0.5 * angle(plain[..., :3], n).mean()
    assert angle(planes[..., :3], n).mean() < 2.0


def test_bad_input_is_a_value_error():
    rgb, mask = blob_atlas(32)
    img = np.dstack([rgb, dither_alpha(mask)])
    with pytest.raises(ValueError, match="quality"):
        encode_atlas(img, 0)
    with pytest.raises(ValueError, match=r"\(H, W, 4\)"):
        encode_atlas(img[..., :3], 80)
    entry, parts = encode_atlas(img, 80)
    with pytest.raises(ValueError, match="corrupt|WEBP"):
        decode_atlas(entry, parts["rgb"][:40], parts["alpha"])
    with pytest.raises(ValueError, match="alpha mask"):
        decode_atlas(entry, parts["rgb"], parts["alpha"][:-1])
    with pytest.raises(ValueError, match="expected WEBP"):
        decode_atlas({**entry, "shape": [64, 64]}, **parts)
    with pytest.raises(ValueError, match="unknown atlas entry"):
        decode_atlas({**entry, "codec": "jpeg"}, **parts)


def test_lossless_keeps_every_texel():
    """(Against lossy planes on a baked cloud's normals: tests/server/test_cloud_baker.py.)"""
    n = normals_atlas()
    img = np.dstack([n, np.full(n.shape[:2], 255, np.uint8)])
    e, parts = encode_atlas(img, 80, lossless=True)
    assert e["codec"] == "webp-lossless"
    np.testing.assert_array_equal(decode_atlas(e, **parts), img)
    assert len(parts["rgb"]) < n.nbytes / 4
    with pytest.raises(ValueError, match="not both"):
        encode_atlas(img, 80, planes=True, lossless=True)
    with pytest.raises(ValueError, match="corrupt|WEBP"):
        decode_atlas(e, parts["rgb"][:30], parts["alpha"])
