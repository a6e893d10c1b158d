"""Tests for the procedural bark and leaf textures (shared/textures.py)."""
from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from shared.plant import textures as T

# Fraction of texels with alpha > 127, per leaf shape (min, max).
COVERAGE = {
    "ovate": (0.45, 0.70),
    "lobed": (0.40, 0.65),
    "small": (0.35, 0.60),
    "needles": (0.20, 0.45),
    "frond": (0.20, 0.50),
    "blade": (0.10, 0.35),
    "shrub": (0.20, 0.55),
}
SEEDS = (0, 1, 2, 7, 123456789)


def _inside(tex: np.ndarray) -> np.ndarray:
    """Mean RGB (3,) float of fully opaque texels."""
    return tex[tex[..., 3] == 255][:, :3].astype(float).mean(axis=0)


def _outside(tex: np.ndarray) -> np.ndarray:
    """Mean RGB (3,) float of fully transparent texels."""
    return tex[tex[..., 3] == 0][:, :3].astype(float).mean(axis=0)


def test_name_tuples():
    assert set(COVERAGE) == set(T.SHAPES) and len(T.SHAPES) == 7
    assert T.BARK_KINDS == ("oak", "conifer", "birch", "shrub", "green")
    assert isinstance(T.SHAPES, tuple) and isinstance(T.BARK_KINDS, tuple)


@pytest.mark.parametrize("size", [8, 16, 64, 256])
@pytest.mark.parametrize("kind", T.BARK_KINDS)
def test_bark_shape_dtype_opaque(kind, size):
    tex = T.bark_texture(kind, seed=3, size=size)
    assert tex.shape == (size, size, 4) and tex.dtype == np.uint8
    assert (tex[..., 3] == 255).all()


@pytest.mark.parametrize("size", [8, 16, 64, 256])
@pytest.mark.parametrize("shape", T.SHAPES)
def test_leaf_shape_dtype(shape, size):
    tex = T.leaf_texture(shape, seed=3, size=size)
    assert tex.shape == (size, size, 4) and tex.dtype == np.uint8
    assert (tex[..., 3] == 0).any() and (tex[..., 3] > 0).any()


def test_default_size_is_256():
    assert T.bark_texture("oak").shape == (256, 256, 4)
    assert T.leaf_texture("ovate").shape == (256, 256, 4)


@pytest.mark.parametrize("kind", T.BARK_KINDS)
def test_bark_deterministic(kind):
    a = T.bark_texture(kind, seed=5, size=64)
    assert a.tobytes() == T.bark_texture(kind, seed=5, size=64).tobytes()
    assert a.tobytes() != T.bark_texture(kind, seed=6, size=64).tobytes()


@pytest.mark.parametrize("shape", T.SHAPES)
def test_leaf_deterministic(shape):
    a = T.leaf_texture(shape, seed=5, size=64)
    assert a.tobytes() == T.leaf_texture(shape, seed=5, size=64).tobytes()
    assert a.tobytes() != T.leaf_texture(shape, seed=6, size=64).tobytes()


def test_seeds_beyond_32_bits_differ():
    a = T.leaf_texture("ovate", seed=1, size=64)
    assert a.tobytes() != T.leaf_texture("ovate", seed=1 + (1 << 32), size=64).tobytes()
    assert a.tobytes() != T.leaf_texture("ovate", seed=-1, size=64).tobytes()


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("shape", T.SHAPES)
def test_leaf_coverage(shape, seed):
    lo, hi = COVERAGE[shape]
    cover = (T.leaf_texture(shape, seed=seed)[..., 3] > 127).mean()
    assert lo <= cover <= hi, f"{shape} seed {seed}: coverage {cover:.3f} not in [{lo}, {hi}]"


@pytest.mark.parametrize("shape", T.SHAPES)
def test_leaf_coverage_independent_of_size(shape):
    c256 = (T.leaf_texture(shape, seed=2, size=256)[..., 3] > 127).mean()
    c512 = (T.leaf_texture(shape, seed=2, size=512)[..., 3] > 127).mean()
    assert abs(c256 - c512) < 0.03


def _near(mask: np.ndarray, r: int) -> np.ndarray:
    """Texels within ``r`` (Chebyshev distance) of a True texel of ``mask``."""
    out = mask.copy()
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            out |= np.roll(np.roll(mask, dy, 0), dx, 1)
    return out


@pytest.mark.parametrize("shape", T.SHAPES)
def test_leaf_alpha_has_a_thin_edge(shape):
    """Alpha is a hard shape: opaque inside, a texel or so of anti-aliasing at the edge."""
    alpha = T.leaf_texture(shape, seed=1)[..., 3]
    shape_mask = alpha > 127
    partial = (alpha > 0) & (alpha < 255)
    assert (alpha == 255).sum() > 0.5 * shape_mask.sum()
    # A one-texel ramp gives about one partial texel per boundary texel; a
    # blurred alpha would give several.
    interior = shape_mask & np.roll(shape_mask, 1, 0) & np.roll(shape_mask, -1, 0) \
        & np.roll(shape_mask, 1, 1) & np.roll(shape_mask, -1, 1)
    boundary = shape_mask & ~interior
    assert partial.sum() < 1.6 * boundary.sum()
    # And the edge is anti-aliased at all, not a jagged 0/255 step.
    assert partial.sum() > 0.5 * boundary.sum()


@pytest.mark.parametrize("shape", ("ovate", "lobed", "small"))
def test_single_leaf_alpha_partial_only_at_the_outline(shape):
    """For one-piece leaves every partial texel is within 2 texels of the outside."""
    for seed in (0, 1, 2):
        alpha = T.leaf_texture(shape, seed=seed)[..., 3]
        partial = (alpha > 0) & (alpha < 255)
        assert not (partial & ~_near(alpha == 0, 2)).any()


@pytest.mark.parametrize("shape", T.SHAPES)
def test_leaf_attached_at_bottom_centre(shape):
    """Row 0 (v = 0) holds the petiole / twig near column size/2 and nothing else."""
    size = 256
    alpha = T.leaf_texture(shape, seed=4, size=size)[..., 3].astype(int)
    centre = slice(size // 2 - size // 16, size // 2 + size // 16)
    assert alpha[0, centre].max() == 255
    assert alpha[0].sum() == alpha[0, centre].sum()
    # The leaf grows upwards from there, towards v = 1, without touching that edge.
    rows = (alpha > 127).sum(axis=1)
    centroid = (rows * np.arange(size)).sum() / rows.sum()
    assert centroid > 0.3 * size
    assert rows[int(0.75 * size):].sum() > 0
    assert alpha[-1].max() == 0 and alpha[:, 0].max() == 0 and alpha[:, -1].max() == 0


@pytest.mark.parametrize("seed", (0, 1))
@pytest.mark.parametrize("shape", T.SHAPES)
def test_leaf_interior_green_dominant(shape, seed):
    tex = T.leaf_texture(shape, seed=seed)
    r, g, b = _inside(tex)
    assert g > r and g > b, (shape, r, g, b)
    # Not just on average: nearly every opaque texel is green (twigs excepted).
    px = tex[tex[..., 3] == 255][:, :3].astype(int)
    green = (px[:, 1] > px[:, 0]) & (px[:, 1] > px[:, 2])
    assert green.mean() > 0.9


def test_leaf_hues_differ_by_shape():
    mean = {s: _inside(T.leaf_texture(s, seed=0)) for s in T.SHAPES}
    lum = {s: m.sum() for s, m in mean.items()}
    # Needles: darker and blue-green (more blue than red).
    assert lum["needles"] < lum["ovate"] and mean["needles"][2] > mean["needles"][0]
    # Birch and grass: lighter, yellow-green (red well above blue).
    for s in ("small", "blade"):
        r, g, b = mean[s]
        assert lum[s] > lum["ovate"] and r > 1.5 * b and r > mean["ovate"][0]


@pytest.mark.parametrize("shape", T.SHAPES)
def test_leaf_outside_colour_is_dilated(shape):
    """RGB under alpha == 0 is the leaf's colour, so mipmaps get no dark fringe."""
    tex = T.leaf_texture(shape, seed=2)
    assert np.abs(_outside(tex) - _inside(tex)).max() < 40
    assert _outside(tex).sum() > 100


def test_leaf_color_argument():
    tex = T.leaf_texture("ovate", seed=0, color=(200, 60, 40))
    r, g, b = _inside(tex)
    assert r > g > b
    assert np.abs(_outside(tex) - _inside(tex)).max() < 40
    # Default colour is used when color is None.
    assert T.leaf_texture("ovate", color=None).tobytes() == T.leaf_texture("ovate").tobytes()


@pytest.mark.parametrize("seed", (0, 1, 2))
@pytest.mark.parametrize("kind", ("oak", "conifer", "shrub"))
def test_bark_brown_dominant(kind, seed):
    r, g, b = T.bark_texture(kind, seed=seed)[..., :3].reshape(-1, 3).astype(float).mean(axis=0)
    assert r > g > b, (kind, r, g, b)


def test_bark_colours():
    mean = {k: T.bark_texture(k, seed=0)[..., :3].reshape(-1, 3).astype(float).mean(axis=0)
            for k in T.BARK_KINDS}
    assert mean["birch"].mean() > 170
    r, g, b = mean["green"]
    assert g > r and g > b
    # Conifer is the reddest, oak the darkest of the brown barks.
    assert mean["conifer"][0] / mean["conifer"][2] > mean["oak"][0] / mean["oak"][2]
    assert mean["oak"].mean() < mean["shrub"].mean()


def _seam_ratio(textures: list[np.ndarray], axis: int) -> float:
    """Mean |last line - first line| over mean |line i - line i+1|, over many textures.

    ``axis`` 1 compares columns (around the branch), 0 rows. About 1 for a
    tileable texture; far above 1 where the two edges do not continue each
    other. Averaging over several seeds keeps single lucky lines out.
    """
    seam, neighbours = 0.0, 0.0
    for tex in textures:
        a = np.moveaxis(tex[..., :3].astype(float), axis, 0)
        seam += np.abs(a[-1] - a[0]).mean()
        neighbours += np.abs(np.diff(a, axis=0)).mean()
    return seam / neighbours


@pytest.mark.parametrize("kind", T.BARK_KINDS)
def test_bark_tiles(kind):
    textures = [T.bark_texture(kind, seed=s) for s in range(6)]
    assert _seam_ratio(textures, axis=1) < 1.6   # u wraps around the branch
    assert _seam_ratio(textures, axis=0) < 1.6   # v repeats along it
    # The same measure flags the texture cut short (its edges no longer meet).
    assert _seam_ratio([t[:, :181] for t in textures], axis=1) > 1.6
    assert _seam_ratio([t[:181] for t in textures], axis=0) > 1.6


def test_noise_helpers_periodic_and_bounded():
    n = T.fractal_noise(64, 4, 3, seed=1, salt=2, octaves=4)
    assert n.shape == (64, 64) and n.dtype == np.float32
    assert 0 <= n.min() and n.max() <= 1 and n.std() > 0.05
    x = np.linspace(0, 5, 50, dtype=np.float32)
    y = np.full_like(x, 1.3)
    a = T.value_noise(x, y, 5, 3, seed=9)
    b = T.value_noise(x + 5, y - 3, 5, 3, seed=9)   # one period on in x, back in y
    np.testing.assert_allclose(a, b, atol=1e-5)
    assert not np.allclose(a, T.value_noise(x, y, 5, 3, seed=10))


@pytest.mark.parametrize("size", [0, 4, 7, 100, 255, -8, 2.5, "256", True, None])
def test_bad_size_raises(size):
    with pytest.raises(ValueError, match=repr(size).replace(".", r"\.")):
        T.bark_texture("oak", size=size)
    with pytest.raises(ValueError, match=repr(size).replace(".", r"\.")):
        T.leaf_texture("ovate", size=size)


def test_bad_names_raise():
    with pytest.raises(ValueError, match="'maple'"):
        T.bark_texture("maple")
    with pytest.raises(ValueError, match="'palm'"):
        T.leaf_texture("palm")
    with pytest.raises(ValueError, match="'Oak'"):
        T.bark_texture("Oak")


@pytest.mark.parametrize("color", [(300, 0, 0), (1, 2), (-1, 0, 0), "green", (np.nan, 0, 0)])
def test_bad_color_raises(color):
    with pytest.raises(ValueError, match="color"):
        T.leaf_texture("ovate", color=color)


@pytest.mark.parametrize("seed", ["1", 1.5, None])
def test_bad_seed_raises(seed):
    with pytest.raises(ValueError, match="seed"):
        T.bark_texture("oak", seed=seed)


def test_save_png_round_trip(tmp_path):
    tex = T.leaf_texture("lobed", seed=1, size=64)
    path = T.save_png(tex, tmp_path / "leaf.png")
    assert path.exists()
    back = np.asarray(Image.open(path))
    assert back.shape == tex.shape and (back == tex).all()
    with pytest.raises(ValueError):
        T.save_png(tex[..., :3], tmp_path / "rgb.png")
