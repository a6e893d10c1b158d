import numpy as np
import pytest

from shared.gl.mipmaps import coverage, mip_chain


def needles(size=128):
    img = np.zeros((size, size, 4), np.uint8)
    img[..., 1] = 120
    img[:, ::8, 3] = 255  # one-texel lines: a plain box filter averages them to alpha 1/8
    return img


def test_plain_box_filter_loses_thin_leaves():
    plain = mip_chain(needles(), cutoff=None)
    assert coverage(plain[3][..., 3] / 255.0, 0.5) < 0.01


def foliage(size=128, seed=0):
    """Irregular thin shapes with soft edges, like an atlas of needles."""
    from scipy import ndimage
    rng = np.random.default_rng(seed)
    field = ndimage.gaussian_filter(rng.normal(size=(size, size)), (0.8, 3.0))
    img = np.zeros((size, size, 4), np.uint8)
    img[..., 1] = 120
    img[..., 3] = np.where(field > 0.12, 255, 0)
    return img


def test_coverage_is_preserved_at_every_level():
    img = foliage()
    target = coverage(img[..., 3] / 255.0, 0.5)
    levels = mip_chain(img, cutoff=0.5)
    plain = mip_chain(img, cutoff=None)
    assert [lv.shape[0] for lv in levels] == [128, 64, 32, 16, 8, 4, 2, 1]
    for lv, pl in zip(levels[1:6], plain[1:6]):
        kept = abs(coverage(lv[..., 3] / 255.0, 0.5) - target)
        lost = abs(coverage(pl[..., 3] / 255.0, 0.5) - target)
        # binary alpha quantises coverage at coarse levels, hence the tolerance
        assert kept < 0.1 and kept <= lost


def test_transparent_texels_keep_their_colour():
    img = needles()
    img[..., 0] = 200  # the dilated colour lives everywhere, also where alpha is 0
    lv = mip_chain(img, cutoff=0.5)[2]
    assert np.all(lv[..., 0] == 200)


def test_bad_input():
    with pytest.raises(ValueError, match="power-of-two"):
        mip_chain(np.zeros((12, 16, 4), np.uint8))
    with pytest.raises(ValueError, match="cutoff"):
        mip_chain(np.zeros((16, 16, 4), np.uint8), cutoff=1.5)
