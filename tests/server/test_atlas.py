import numpy as np
import pytest

from server.bake.atlas import dilate_rgba, layout, nearest_flat, smooth_normals
from shared.cloud.dither import dither_alpha


def test_layout_rects_fit_do_not_overlap_and_keep_density():
    rng = np.random.default_rng(0)
    ext = rng.uniform(0.2, 3.0, (60, 2))
    rects, density = layout(ext, atlas_size=512, padding=3)
    x, y, w, h = rects.T
    assert x.min() >= 3 and y.min() >= 3 and (x + w).max() <= 512 and (y + h).max() <= 512
    occ = np.zeros((512, 512), int)
    for xi, yi, wi, hi in rects:
        occ[yi - 3:yi + hi + 3, xi - 3:xi + wi + 3] += 1
    inner = np.zeros_like(occ)
    for xi, yi, wi, hi in rects:
        inner[yi:yi + hi, xi:xi + wi] += 1
    assert inner.max() == 1, "rectangles overlap"
    # texel density is the same for every billboard (rounding up only)
    assert np.all(np.abs(w - ext[:, 0] * density) <= 1.0 + 1e-9)
    assert (w * h).sum() > 0.5 * 512 * 512, "atlas badly filled"


def test_layout_errors():
    with pytest.raises(ValueError, match="power of two"):
        layout(np.ones((2, 2)), atlas_size=500)
    with pytest.raises(ValueError, match="positive"):
        layout(np.array([[1.0, -1.0]]))


def test_dither_reveals_progressively():
    cov = np.zeros((64, 64), bool)
    cov[8:56, 8:56] = True
    a = dither_alpha(cov) / 255.0
    assert np.all(a[~cov] == 0)
    shown = [np.mean(a[cov] >= t) for t in (1.0, 0.9, 0.8, 0.7, 0.6, 0.5)]
    assert shown[0] == 0.0 and shown[-1] == 1.0
    assert all(b > a_ for a_, b in zip(shown, shown[1:]))
    # evenly: each 0.1 step reveals about a fifth
    assert np.allclose(np.diff(shown), 0.2, atol=0.05)


def test_dilate_fills_from_nearest_inside():
    img = np.zeros((8, 8, 4), np.uint8)
    mask = np.zeros((8, 8), bool)
    img[2, 2] = (255, 0, 0, 9)
    mask[2, 2] = True
    img[6, 6] = (0, 0, 255, 9)
    mask[6, 6] = True
    near = nearest_flat(mask)
    out = dilate_rgba(img, near)
    assert tuple(out[0, 0]) == (255, 0, 0, 9) and tuple(out[7, 7]) == (0, 0, 255, 9)
    alpha = np.where(mask, 200, 0).astype(np.uint8)
    out = dilate_rgba(img, near, alpha)
    assert tuple(out[0, 0]) == (255, 0, 0, 0) and tuple(out[2, 2]) == (255, 0, 0, 200), "alpha replaced, colour kept"
    assert np.array_equal(img[2, 2], (255, 0, 0, 9)), "the input is not written"
    with pytest.raises(ValueError, match="one index per texel"):
        dilate_rgba(img, near[:-1])


def _encode(n):
    n = np.asarray(n, np.float64)
    return np.clip(np.rint((n / np.linalg.norm(n, axis=-1, keepdims=True) + 1) * 127.5), 0, 255).astype(np.uint8)


def test_smooth_normals_averages_noise_inside_a_rectangle_and_keeps_its_neighbour_out():
    rng = np.random.default_rng(3)
    img = np.zeros((24, 40, 4), np.uint8)
    mask = np.zeros((24, 40), bool)
    # rectangle A: leaf normals scattered around +y (noise at texel scale); rectangle B, 4 texels
    # away (padding 2 each side): all +x
    noisy = np.array([0.0, 1.0, 0.0]) + rng.normal(0, 0.6, (16, 16, 3))
    img[4:20, 2:18, :3], img[4:20, 22:38, :3] = _encode(noisy), _encode([1.0, 0.0, 0.0])
    img[..., 3] = 200
    mask[4:20, 2:18] = mask[4:20, 22:38] = True
    mask[10, 5] = False  # a hole: its texel is left as it was
    img[10, 5, :3] = (9, 9, 9)
    out = smooth_normals(img, mask, 2.0, reach=2)  # wide enough to reach B, but held to 2 texels
    dec = lambda a: a[..., :3].astype(np.float64) / 127.5 - 1
    a_in, a_out = dec(img[4:20, 2:18])[mask[4:20, 2:18]], dec(out[4:20, 2:18])[mask[4:20, 2:18]]
    # the noise falls: normals lie closer to +y and to each other
    assert a_out[:, 1].mean() > a_in[:, 1].mean() + 0.1
    assert a_out.std(axis=0).sum() < 0.6 * a_in.std(axis=0).sum()
    assert np.allclose(np.linalg.norm(a_out, axis=1), 1.0, atol=0.02)  # renormalised
    # B is untouched, its edge column included: nothing of A reached it
    assert np.array_equal(out[4:20, 22:38], img[4:20, 22:38])
    assert np.array_equal(out[..., 3], img[..., 3]) and tuple(out[10, 5, :3]) == (9, 9, 9)
    assert np.array_equal(out[~mask], img[~mask])
    assert np.array_equal(smooth_normals(img, mask, 0.0, reach=2), img)


@pytest.mark.parametrize("kw", [dict(sigma=-1.0, reach=2), dict(sigma=float("nan"), reach=2),
                                dict(sigma=1.0, reach=0)])
def test_smooth_normals_names_bad_settings(kw):
    img, mask = np.zeros((8, 8, 4), np.uint8), np.ones((8, 8), bool)
    with pytest.raises(ValueError, match="sigma"):
        smooth_normals(img, mask, **kw)
    with pytest.raises(ValueError, match="must be"):
        smooth_normals(img[..., :3], mask, 1.0, 2)
