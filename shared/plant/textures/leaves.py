"""Procedural leaves: broadleaf, lobed, small, needle sprays, fronds, grass, shrub twigs.

Each ``_leaf_<shape>(x, y, px, seed, parts)`` unions its pieces into
``parts`` in leaf space (see :mod:`shared.plant.textures.leaf_parts`);
:func:`leaf_texture` turns the union into alpha and colours it.
"""
from __future__ import annotations

import numpy as np

from shared.plant.textures.leaf_parts import (_Parts, _beta_profile, _coverage, _line, _midrib, _organ_table,
                                              _petiole_width, _pinnate_veins, _radiating, _segment_into,
                                              _single_leaf, _smax, _strip, _twig, _window)
from shared.plant.textures.noise import _check_seed, _grid_noise, _rand, fractal_noise
from shared.plant.textures.texels import _F, _check_color, _check_size, _mix, _rgb, _smoothstep, _to_uint8, _uv

SHAPES = ("ovate", "lobed", "small", "needles", "frond", "blade", "shrub")
LEAF_ATTACH_UV = (0.5, 0.0)


def _leaf_ovate(x, y, px, seed, parts):
    """Beech-like: ovate-elliptic, acute tip, straight parallel veins."""
    r = _rand(seed, 100, 6)
    base, tip = 0.05, 0.975 - 0.02 * r[0]
    t = np.clip((y - _F(base)) / _F(tip - base), 0, 1)
    n_veins = 8 + int(r[1] * 4)
    width = 0.37 + 0.04 * r[2]
    # A faint wave ending at each vein gives beech's slightly undulate margin;
    # the last fifth narrows faster into a short, acute tip.
    wave = 1 + _F(0.012) * np.cos(_F(2 * np.pi * n_veins) * t)
    point = 1 - _F(0.3) * _smoothstep(0.78, 1.0, t)
    hw = _F(width) * _beta_profile(t, 0.7, 0.85) * wave * point
    centre = _F(0.02 * (r[3] - 0.5)) * np.sin(_F(np.pi) * t)
    X = x - centre
    veins = np.maximum(
        _midrib(X, y, px, base, tip, 0.006, 0.0015),
        0.55 * _pinnate_veins(X, y, px, base + 0.06, tip - 0.14, n_veins, np.radians(50), 0.6, 0.0025, 0.3),
    )
    asym = _F(1 + 0.06 * (r[4] - 0.5))
    _single_leaf(parts, x, y, px, hw * asym, hw / asym, centre, base, tip, veins)


def _leaf_lobed(x, y, px, seed, parts):
    """Oak-like: obovate, narrow base, 4-5 rounded lobes a side, rounded sinuses."""
    r = _rand(seed, 200, 40)
    base, tip = 0.05, 0.975
    length = tip - base
    t = np.clip((y - _F(base)) / _F(length), 0, 1)
    n = 4 + int(r[0] * 2)
    spacing = 0.8 / n

    def envelope(tt):   # obovate: widest ~2/3 of the way up, as oak is
        return _F(0.45) * _beta_profile(tt, 1.1, 0.5)

    body = envelope(t) * _F(0.5)                     # leaf body between the sinuses, (size, 1)
    size = x.shape[1]
    d_blade = np.empty((y.shape[0], size), _F)
    veins = np.zeros_like(d_blade)
    for side, sign, cols in ((0, -1.0, slice(0, size // 2)), (1, 1.0, slice(size // 2, size))):
        ax = np.abs(x[:, cols])
        hw = np.broadcast_to(body, (y.shape[0], ax.shape[1]))
        offset = 0.0 if side == 0 else 0.45          # lobes alternate
        for k in range(n):
            tk = 0.08 + spacing * (k + 0.35 + offset * (k < n - 1))
            env_k = float(envelope(np.float32(tk)))
            reach = env_k * (0.85 + 0.3 * r[1 + k + 10 * side])
            # A lobe is a half ellipse standing on the body, a little less
            # tall than the lobe spacing so a sinus stays open between
            # neighbours (the smooth maximum rounds it); shearing it with |x|
            # points the lobe at the tip.
            dt = (t - _F(tk) - _F(0.25) * ax) * _F(1 / (0.42 * spacing))
            bump = np.sqrt(np.clip(1 - dt * dt, 0, 1))
            lobe = (_F(0.5 * env_k) + _F(reach - 0.5 * env_k) * bump) * (np.abs(dt) < 1)
            hw = _smax(hw, lobe, 0.035)
            yk = base + (tk + 0.25 * reach * 0.8) * length
            _segment_into(veins, x, y, 0.0, yk - 0.45 * reach, sign * reach * 0.8, yk, 0.0018, px, 0.5)
        # Rounded terminal lobe.
        dt = (t - _F(0.91)) * _F(1 / 0.09)
        hw = _smax(hw, _F(0.13) * np.sqrt(np.clip(1 - dt * dt, 0, 1)), 0.03)
        d_blade[:, cols] = ax - hw
    d_blade = np.maximum(d_blade, np.maximum(_F(base) - y, y - _F(tip)))
    veins = np.maximum(veins, _midrib(x, y, px, base, tip, 0.0065, 0.0015))
    pw = _F(_petiole_width(px))
    parts.add(_strip(x, y, _F(0), pw, pw, -1.0, base + 0.02), vein=0.8)
    parts.add(d_blade, vein=veins, shade=_F(1.03) - _F(0.08) * (x >= 0))


def _leaf_small(x, y, px, seed, parts):
    """Birch-like: triangular-ovate, broad base, drawn-out tip, double-serrate."""
    r = _rand(seed, 300, 6)
    base, tip = 0.12, 0.975
    t = np.clip((y - _F(base)) / _F(tip - base), 0, 1)
    n_teeth = 13 + int(r[0] * 5)
    # Sawtooth that rises towards the tip then drops: the teeth point forwards.
    saw = (t * _F(n_teeth) + _F(r[1])) % 1
    saw2 = (t * _F(2 * n_teeth)) % 1
    teeth = _F(0.07) * (1 - saw) + _F(0.03) * (1 - saw2)
    teeth *= _smoothstep(0.03, 0.12, t) * (1 - _smoothstep(0.8, 0.97, t))
    width = 0.42 + 0.04 * r[2]
    hw = _F(width) * _beta_profile(t, 0.38, 1.25) * (1 - teeth)
    veins = np.maximum(
        _midrib(x, y, px, base, tip, 0.0055, 0.0015),
        0.5 * _pinnate_veins(x, y, px, base + 0.03, tip - 0.3, 7, np.radians(42), 0.5, 0.0022, 0.25),
    )
    _single_leaf(parts, x, y, px, hw, hw, _F(0), base, tip, veins)


def _leaf_needles(x, y, px, seed, parts):
    """Conifer spray: a twig with thin needles on both sides, pointing forward."""
    top = 0.95
    centre = _twig(parts, x, y, px, top, 0.011, 0.004, 0.02, seed, 400)
    # Two ranks of needles at different angles, as on a real shoot seen from above.
    # (angle from twig, length, spacing, first attachment, half width, forward curve, salt)
    layers = ((72, 0.34, 0.016, 0.04, 0.0055, 0.5, 410), (42, 0.25, 0.02, 0.05, 0.005, 0.4, 420))
    for angle_deg, length, spacing, y_start, hw0, bend, salt in layers:
        hw0 = _F(max(hw0, 0.7 * px))
        angle = np.radians(angle_deg)
        n = int((top - 0.04 - y_start) / spacing)
        j = _rand(seed, salt, 4 * n).reshape(2, 2 * n)
        k = np.repeat(np.arange(n), 2)
        yk = y_start + k * spacing + (j[0] - 0.5) * 0.4 * spacing
        lk = length * (1 - 0.45 * yk) * (0.8 + 0.3 * j[1])
        lk = np.minimum(lk, (0.985 - yk) / np.cos(angle))   # stay inside the texture
        # New growth near the twig tip is lighter; each needle differs a bit.
        shade = 0.82 + 0.3 * j[1] + 0.25 * np.clip((yk - 0.75) / 0.2, 0, 1)
        table = _organ_table(yk, lk, shade)
        reach = length * np.sin(angle) + 0.05
        cols = _window(x.shape[1], -reach, reach, 0, 1)[1]

        def needle_width(s, idx, hw0=hw0):
            return hw0 * np.sqrt(np.clip((1 - s) * 3, 0, 1))   # pointed tip

        _radiating(parts, x[:, cols] - centre, y, px, n, y_start, spacing, angle, bend, 0.0,
                   table, needle_width, hw0 * 0.3, 0.25, cols)


def _leaf_frond(x, y, px, seed, parts):
    """Fern frond: a rachis with pinnae, longest low down, shrinking to the tip."""
    r = _rand(seed, 500, 2)
    top = 0.975
    t_row = np.clip(y / _F(top), 0, 1)
    centre = _F(0.04 * (r[0] - 0.5)) * t_row * t_row
    hw_r = np.maximum(_F(0.0075) - _F(0.005) * t_row, _F(0.7 * px))
    parts.add(_strip(x, y, centre, hw_r, hw_r, -1.0, top), vein=1.0, shade=0.95)
    y_start, y_end, spacing = 0.09, 0.95, 0.041
    n = int((y_end - y_start) / spacing) + 1
    j = _rand(seed, 510, 2 * n)
    k = np.repeat(np.arange(n), 2)
    side = np.tile([0, 1], n)
    yk = y_start + k * spacing + 0.5 * spacing * side        # sub-opposite pinnae
    tk = np.clip((yk - y_start) / (y_end - y_start), 0, 1)
    # Lanceolate outline of the whole frond: short pinnae at base and tip.
    lk = (0.42 * np.clip(np.sin(np.pi * tk ** 0.5), 0, 1) ** 0.9 + 0.025) * (0.92 + 0.16 * j)
    table = _organ_table(yk, lk, 1.0 + 0.06 * (j - 0.5))
    w0 = np.minimum(0.02, 0.007 + 0.035 * lk).astype(_F)
    lobes = np.maximum(np.round(lk / 0.03), 1).astype(_F)

    def pinna_width(s, idx):
        # Pinnules: the margin swells and pinches ``lobes`` times along the pinna
        # (a parabola per lobe: cheaper than a cosine on every texel).
        z = s * np.take(lobes, idx)
        g = z - np.rint(z)
        lobing = _F(0.6) + _F(0.4) * (1 - 4 * g * g)
        return np.take(w0, idx) * np.sqrt(np.clip(1 - s * s, 0, 1)) * lobing

    _radiating(parts, x - centre, y, px, n, y_start, spacing, np.radians(62), 0.45, 0.5 * spacing,
               table, pinna_width, 0.0012, 0.5)


def _leaf_blade(x, y, px, seed, parts):
    """Grass: 3-5 thin tapering blades fanning out from the base, curving over."""
    r = _rand(seed, 600, 32)
    n = 3 + int(r[0] * 3)
    spread = np.linspace(-0.3, 0.3, n)
    for i in range(n):
        lean = spread[i] + 0.08 * (r[1 + i] - 0.5)
        length = 0.72 + 0.25 * r[8 + i]
        w0 = (0.04 + 0.016 * r[16 + i]) * (4 / n) ** 0.5   # fewer blades: broader ones
        bend = np.sign(lean) * (0.08 + 0.2 * r[24 + i])
        x0 = 0.03 * (r[24 + i] - 0.5)
        slope = np.tan(lean)
        reach = abs(x0 + slope * length + bend * length * length) + w0
        if reach > 0.45:  # keep the blade tip inside the texture
            slope, bend = slope * 0.45 / reach, bend * 0.45 / reach
        t = np.clip(y / _F(length), 0, 1)
        centre = _F(x0) + _F(slope) * y + _F(bend) * y * y
        hw = _F(w0) * (1 - t) ** _F(0.6) * (_F(0.75) + _F(0.25) * _smoothstep(0, 0.15, t))
        d = _strip(x, y, centre, hw, hw, -1.0, length)
        # Blades are folded along the midrib, so one half catches more light.
        fold = (_F(1.05) - _F(0.15) * (x >= centre)) * _F(0.88 + 0.24 * r[1 + i])
        parts.add(d, vein=_line(x - centre, _F(0.15 * w0), px) * _F(0.6), shade=fold)


def _leaf_shrub(x, y, px, seed, parts):
    """Shrub: a short twig carrying 3-5 small elliptic leaves."""
    r = _rand(seed, 700, 40)
    n = 3 + int(r[0] * 3)
    top = 0.42 + 0.1 * r[1]
    centre = _twig(parts, x, y, px, top, 0.009, 0.005, 0.015, seed, 710)[:, 0]
    size = centre.shape[0]
    grow = 1.0 + 0.08 * (5 - n)        # fewer leaves: each one larger
    for i in range(n):
        if i == n - 1:     # the terminal leaf carries on from the twig's top
            ya, phi, length = top, 0.12 * (r[2] - 0.5), 0.5
        else:
            side = 1 if i % 2 else -1
            ya = 0.1 + (top - 0.12) * (i + 0.5) / max(n - 1, 1)
            phi = side * (0.65 + 0.35 * r[3 + i])
            length = (0.38 + 0.08 * r[10 + i]) * grow
        xa = float(centre[min(int(ya * size), size - 1)])
        sin_p, cos_p = float(np.sin(phi)), float(np.cos(phi))
        # Shrink the leaf until its tip stays inside the texture.
        room = min((0.47 - abs(xa)) / max(abs(sin_p), 1e-3), (0.98 - ya) / max(cos_p, 1e-3))
        length = min(length, room)
        pet = 0.05 * length
        blade = length - pet
        half = 0.27 * blade
        # Corners of the leaf's bounding box, to work on that window only.
        cx = [xa + a * sin_p + b * cos_p for a in (0, length) for b in (-half, half)]
        cy = [ya + a * cos_p - b * sin_p for a in (0, length) for b in (-half, half)]
        rows, cols = _window(size, min(cx), max(cx), min(cy), max(cy))
        xs, ys = x[:, cols] - _F(xa), y[rows] - _F(ya)
        a = xs * _F(sin_p) + ys * _F(cos_p)
        b = xs * _F(cos_p) - ys * _F(sin_p)
        t = np.clip((a - _F(pet)) * _F(1 / blade), 0, 1)
        hw = _F(half) * np.sqrt(np.clip(t * (1 - t) * 4, 0, 1)) * (1 - _F(0.25) * t * t)
        d_blade = np.maximum(np.abs(b) - hw, np.maximum(_F(pet) - a, a - _F(length)))
        pw = _F(_petiole_width(px) * 0.8)
        d_pet = np.maximum(np.abs(b) - pw, np.maximum(-a, a - _F(pet + 0.02)))
        veins = np.maximum(
            _midrib(b, a, px, pet, length, 0.004, 0.001),
            0.45 * _pinnate_veins(b, a, px, pet + 0.03, length - 0.08, 5, np.radians(45), 0.8, 0.0018),
        )
        parts.add(d_pet, vein=0.7, rows=rows, cols=cols)
        fold = (_F(1.04) - _F(0.1) * (b >= 0)) * _F(0.9 + 0.2 * r[20 + i])
        parts.add(d_blade, vein=veins, shade=fold, rows=rows, cols=cols)


_LEAF = {
    "ovate": (_leaf_ovate, (72, 118, 40)),
    "lobed": (_leaf_lobed, (62, 102, 38)),
    "small": (_leaf_small, (112, 152, 50)),
    "needles": (_leaf_needles, (34, 74, 56)),
    "frond": (_leaf_frond, (76, 136, 46)),
    "blade": (_leaf_blade, (118, 160, 60)),
    "shrub": (_leaf_shrub, (66, 112, 46)),
}
_TWIG_RGB = (96, 72, 52)


def _colour_leaf(parts: _Parts, alpha, base, size, seed) -> np.ndarray:
    """Planar RGB (3, size, size): base colour, shading, veins, twig, mottling."""
    mottle = fractal_noise(size, 4, 4, seed, 90, octaves=3)
    fine = _grid_noise(size, min(64, size), min(64, size), seed, 91)
    bright = parts.shade * (_F(0.88) + _F(0.24) * mottle) * (_F(0.96) + _F(0.08) * fine)
    rgb = _rgb(base) * bright
    # Patches drift towards yellow: leaves are never one flat green.
    rgb = rgb + _rgb((18, 10, -6)) * _smoothstep(0.45, 0.8, mottle)
    light = np.minimum(np.asarray(base, _F) * _F(1.3) + _F(18), _F(255))
    light[2] = min(base[2] * 1.1, 255)
    rgb = _mix(rgb, light, parts.vein * _F(0.6))
    rgb = _mix(rgb, _TWIG_RGB, parts.twig)
    # Colour-dilate: texels outside the leaf take its mean colour, so filtered
    # and mipmapped lookups at the edge do not darken.
    w = float(alpha.sum())
    mean = (rgb * alpha).sum(axis=(1, 2)) / _F(w) if w > 0 else np.asarray(base, _F)
    mean = _rgb(np.clip(mean, 0, 255))
    return mean + (rgb - mean) * (alpha > 0)


def leaf_texture(shape: str, seed: int = 0, size: int = 256, color=None) -> np.ndarray:
    """Leaf of ``shape`` (one of ``SHAPES``), RGBA uint8 (size, size, 4).

    Alpha is the leaf shape; the leaf base (petiole, or twig end for sprays
    and clusters) is at ``LEAF_ATTACH_UV`` = (0.5, 0.0), the tip towards v = 1.
    ``color`` is an optional (r, g, b) in 0..255 replacing the shape's own
    base green; veins, mottling and shading are derived from it.
    """
    if shape not in _LEAF:
        raise ValueError(f"unknown leaf shape {shape!r}; expected one of {SHAPES}")
    size = _check_size(size)
    seed = _check_seed(seed)
    base = _check_color(color)
    builder, default_rgb = _LEAF[shape]
    if base is None:
        base = np.asarray(default_rgb, _F)
    px = 1.0 / size
    u, v = _uv(size)
    parts = _Parts(size)
    builder(u - _F(0.5), v, px, seed, parts)
    alpha = _coverage(parts.d, px)
    return _to_uint8(_colour_leaf(parts, alpha, base, size, seed), alpha)
