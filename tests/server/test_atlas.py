import numpy as np
import pytest

from server.bake.atlas import dilate_rgba, layout, nearest_flat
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
