"""Signed-distance pieces that leaf textures are built from.

Leaf builders work in leaf space: x = u - 0.5 in [-0.5, 0.5] across, shape
(1, size); y = v in [0, 1] from the base up, shape (size, 1). Anything that
depends on y alone (profiles, centre lines) is computed once per row and
broadcast, which keeps the builders cheap. Distances are in texture units
(1 texel = px) and negative inside. Each builder unions its pieces (blades,
petioles, twigs, needles) into a :class:`_Parts`, whose distance field
:func:`_coverage` turns into anti-aliased alpha.
"""
from __future__ import annotations

import numpy as np

from shared.plant.textures.noise import _rand
from shared.plant.textures.texels import _F

_OUTSIDE = 1.0  # distance used where a part does not exist; far beyond any edge


class _Parts:
    """Union of leaf parts, each a signed distance plus colouring fields.

    All fields are (size, size) float32. Where parts overlap, the one the
    texel is deepest inside wins, so its veins, shade and twig mask show.
    """

    def __init__(self, size: int):
        shape = (size, size)
        self.d = np.full(shape, _OUTSIDE, _F)
        self.vein = np.zeros(shape, _F)   # 0..1, towards the lighter vein colour
        self.shade = np.ones(shape, _F)   # brightness factor
        self.twig = np.zeros(shape, _F)   # 0..1, towards the woody twig colour

    def add(self, d, vein=0.0, shade=1.0, twig=0.0, rows=slice(None), cols=slice(None)) -> None:
        """Union in a part given on the window ``[rows, cols]`` (default: all)."""
        cur = self.d[rows, cols]
        win = d < cur
        self.d[rows, cols] = np.minimum(cur, d)
        for field, value in ((self.vein, vein), (self.shade, shade), (self.twig, twig)):
            f = field[rows, cols]
            field[rows, cols] = f + (value - f) * win


def _window(size: int, x0: float, x1: float, y0: float, y1: float) -> tuple[slice, slice]:
    """Row and column slices of the texels whose centres may lie in a leaf-space box."""
    pad = 2.0 / size

    def span(a, b, offset):
        lo = int(np.floor((min(a, b) + offset - pad) * size))
        hi = int(np.ceil((max(a, b) + offset + pad) * size))
        return slice(max(lo, 0), max(min(hi, size), 0))

    return span(y0, y1, 0.0), span(x0, x1, 0.5)


def _strip(x, y, centre, hw_left, hw_right, y0, y1):
    """Distance to ``centre - hw_left < x < centre + hw_right`` for y0 < y < y1.

    ``centre`` and the half widths are per-row (size, 1) arrays or scalars;
    the across-distance is corrected for slope later, in ``_coverage``.
    """
    dx = x - centre
    hw = hw_left if hw_right is hw_left else hw_left + (hw_right - hw_left) * (dx >= 0)
    ends = np.maximum(_F(y0) - y, y - _F(y1))
    return np.maximum(np.abs(dx) - hw, ends)


def _beta_profile(t, p: float, q: float):
    """``t**p * (1-t)**q`` scaled to peak 1 (at t = p/(p+q)); t in [0, 1].

    Small ``p`` gives a broad base, ``q`` < 1 a rounded tip, > 1 a pointed one.
    """
    m = p / (p + q)
    return (t ** _F(p)) * ((1 - t) ** _F(q)) * _F(1.0 / (m ** p * (1 - m) ** q))


def _smax(a, b, k: float):
    """Smooth maximum: like max(a, b) but rounds the crease (fills sinuses)."""
    h = np.clip(0.5 + 0.5 * (a - b) / _F(k), 0, 1)
    return b + (a - b) * h + _F(k) * h * (1 - h)


def _line(d_across, width, px):
    """0..1 intensity, at distance ``d_across``, of a line of half width ``width``."""
    return np.clip(1 - (np.abs(d_across) - width) * _F(1.0 / px), 0, 1)


def _pinnate_veins(X, y, px, y_first, y_last, n: int, angle: float,
                   bend: float, width: float, right_shift: float = 0.0):
    """Lateral veins leaving a midrib at ``X = 0`` towards the tip.

    A texel is projected back along the vein direction onto the midrib; the
    nearest of ``n`` evenly spaced attachment points says which vein it is
    near and how far, so all veins cost one vectorised pass.
    """
    ax = np.abs(X)
    spacing = (y_last - y_first) / max(n - 1, 1)
    ya = y - ax * _F(1 / np.tan(angle)) - _F(bend) * ax * ax - _F(y_first)
    if right_shift:
        ya = ya - _F(right_shift * spacing) * (X >= 0)
    k = np.rint(ya * _F(1 / spacing))
    valid = (k >= 0) & (k < n)
    across = (ya - k * _F(spacing)) * _F(np.sin(angle))
    taper = np.clip(1 - 2 * ax, 0.2, 1)
    return _line(across, _F(width), px) * taper * valid


def _midrib(X, y, px, y0, y1, w0, w1):
    """Midrib intensity along ``X = 0`` from y0 to y1, half width w0 -> w1."""
    t = np.clip((y - _F(y0)) / _F(y1 - y0), 0, 1)
    w = _F(w0) + (_F(w1) - _F(w0)) * t
    inside = (y >= _F(y0)) & (y <= _F(y1))
    return _line(X, w, px) * inside


def _petiole_width(px) -> float:
    """Half width of a petiole / thin stalk, never thinner than one texel."""
    return max(0.007, 0.75 * px)


def _single_leaf(parts, x, y, px, hw_left, hw_right, centre, base, tip, veins):
    """Union in a blade (per-row half widths) plus its petiole down to row 0."""
    d_blade = _strip(x, y, centre, hw_left, hw_right, base, tip)
    pw = _F(_petiole_width(px))
    parts.add(_strip(x, y, _F(0), pw, pw, -1.0, base + 0.02), vein=0.8)
    fold = _F(1.03) - _F(0.08) * (x >= centre)  # the halves tilt differently to the light
    parts.add(d_blade, vein=veins, shade=fold)


def _segment_into(out, x, y, x0, y0, x1, y1, width, px, strength) -> None:
    """Max a straight vein segment (x0, y0)-(x1, y1) into ``out`` (size, size)."""
    rows, cols = _window(out.shape[0], x0, x1, y0, y1)
    xs, ys = x[:, cols], y[rows]
    dx, dy = x1 - x0, y1 - y0
    s = np.clip(((xs - _F(x0)) * _F(dx) + (ys - _F(y0)) * _F(dy)) * _F(1 / (dx * dx + dy * dy)), 0, 1)
    ex = xs - _F(x0) - s * _F(dx)
    ey = ys - _F(y0) - s * _F(dy)
    line = _line(np.sqrt(ex * ex + ey * ey), _F(width), px) * _F(strength)
    np.maximum(out[rows, cols], line, out=out[rows, cols])


def _twig(parts, x, y, px, top, w0, w1, wiggle, seed, salt):
    """Union in a woody twig from row 0 up to ``top``; returns its centre (size, 1)."""
    r = _rand(seed, salt, 2)
    t = np.clip(y / _F(top), 0, 1)
    centre = _F(wiggle) * np.sin(_F(np.pi * (1.2 + 0.6 * r[0])) * t + _F(6.28 * r[1])) * t
    hw = np.maximum(_F(w0) + (_F(w1) - _F(w0)) * t, _F(0.75 * px))
    parts.add(_strip(x, y, centre, hw, hw, -1.0, top), twig=1.0)
    return centre


def _radiating(parts, X, y, px, n, y_start, spacing, angle, bend, shift, table, hw_fn,
               vein_w, vein_k, cols=slice(None)):
    """Union in thin organs (needles, pinnae) leaving a central axis at ``X = 0``.

    Organ ``k`` on each side starts near ``y_start + k * spacing`` (+ ``shift``
    on the right), leaves at ``angle`` (radians from the axis, towards the
    tip) and curves forward by ``bend``. A texel is projected back along that
    curve onto the axis; the organs starting just below and just above the
    projection are the only ones it can lie on, so two vectorised passes
    cover them all. ``table`` holds per-organ "y" start, "len", "shade", each
    (2 * n,) indexed by ``2 * k + side``; ``hw_fn(s, idx)`` is the half width
    at fraction ``s`` of the length. ``X`` covers the texture columns ``cols``
    only, so organs that cannot reach the edges cost less.
    """
    ax = np.abs(X)
    side = (X >= 0).astype(np.int32)
    sin_t, cos_t = _F(np.sin(angle)), _F(np.cos(angle))
    ya = y - ax * (cos_t / sin_t) - _F(bend / sin_t ** 3) * ax * ax - _F(y_start) - _F(shift) * side
    k_lo = np.floor(ya * _F(1 / spacing)).astype(np.int32)
    for dk in (0, 1):
        k = k_lo + dk
        valid = (k >= 0) & (k < n)
        idx = np.clip(k, 0, n - 1) * 2 + side
        dy = y - np.take(table["y"], idx)
        lk = np.take(table["len"], idx)
        along = ax * sin_t + dy * cos_t
        across = ax * cos_t - dy * sin_t + _F(bend) * along * along
        s = np.clip(along / lk, 0, 1)
        d = np.maximum(np.abs(across) - hw_fn(s, idx), np.maximum(-along, along - lk))
        d = d + _F(2 * _OUTSIDE) * ~valid        # never wins the union
        parts.add(d, vein=_line(across, _F(vein_w), px) * _F(vein_k),
                  shade=np.take(table["shade"], idx), cols=cols)


def _organ_table(y, length, shade) -> dict:
    """Per-organ float32 parameter arrays for ``_radiating``."""
    return {"y": np.asarray(y, _F), "len": np.maximum(np.asarray(length, _F), _F(1e-3)),
            "shade": np.asarray(shade, _F)}


def _one_sided_slope(d: np.ndarray, axis: int) -> np.ndarray:
    """|d'| along ``axis`` per texel: the smaller of the forward and backward step.

    Where two parts meet, or a profile steps between rows, ``d`` jumps; the
    jump shows on one side only, so taking the smaller step ignores it.
    """
    step = np.abs(np.diff(d, axis=axis))
    first = np.take(step, [0], axis=axis)
    last = np.take(step, [-1], axis=axis)
    return np.minimum(np.concatenate([step, last], axis=axis), np.concatenate([first, step], axis=axis))


def _coverage(d: np.ndarray, px: float) -> np.ndarray:
    """Anti-aliased coverage (0..1) from a signed distance field, (size, size).

    The builders' distances are exact across a strip but stretched where its
    edge slopes; dividing by the gradient length turns them into texel
    distances. The clamp keeps any leftover jump from faking an edge.
    """
    gx = _one_sided_slope(d, 1)
    gy = _one_sided_slope(d, 0)
    g = np.clip(np.sqrt(gx * gx + gy * gy) * _F(1 / px), 1, 64)
    return np.clip(_F(0.5) - d / (_F(px) * g), 0, 1)
