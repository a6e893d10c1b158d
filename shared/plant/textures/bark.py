"""Procedural bark: oak, conifer, birch, shrub and green stems.

Each builder takes (size, u (1, size), v (size, 1), seed) and returns planar
RGB (3, size, size) float32 in about 0..255. Everything it uses is periodic
in u and v (whole cells per texture, wrapping rolls), so the result tiles.
"""
from __future__ import annotations

import numpy as np

from shared.plant.textures.noise import _check_seed, _grid_noise, _voronoi, fractal_noise
from shared.plant.textures.texels import _F, _check_size, _emboss, _mix, _smoothstep, _to_uint8, _uv

BARK_KINDS = ("oak", "conifer", "birch", "shrub", "green")


def _bark_oak(size, u, v, seed):
    """Dark grey-brown: rough vertical ridges parted by deep, dark furrows."""
    # Ridges follow a phase that runs around the branch; warping it makes
    # them wander, pinch and widen, and the furrow width varies on its own.
    warp = fractal_noise(size, 3, 3, seed, 10, octaves=4) - _F(0.5)
    sway = fractal_noise(size, 8, 2, seed, 11, octaves=2) - _F(0.5)
    phase = u * _F(10) + warp * _F(2.2) + sway * _F(1.5)
    across = np.abs(phase - np.floor(phase) - _F(0.5)) * 2      # 0 on a ridge, 1 in a furrow
    width = _F(0.4) + _F(0.45) * fractal_noise(size, 6, 3, seed, 12, octaves=2)
    ridge = 1 - _smoothstep(0.0, 1.0, (across - width) * _F(1 / 0.35) + _F(0.6))
    # Shallower fissures break the ridges across into long blocks.
    c = _grid_noise(size, min(4, size), min(14, size), seed, 13)
    breaks = (1 - _smoothstep(0.02, 0.14, np.abs(c - _F(0.5))))
    breaks *= _smoothstep(0.55, 0.7, _grid_noise(size, 6, 6, seed, 14))
    fibre = fractal_noise(size, 48, 6, seed, 15, octaves=2)
    rough = fractal_noise(size, 24, 24, seed, 16, octaves=3)
    top = _F(0.45) + _F(0.3) * fibre + _F(0.4) * rough - _F(0.25) * across
    height = ridge * top * (1 - _F(0.4) * breaks) + _F(0.1) * rough
    rgb = _mix((28, 22, 18), (118, 106, 94), np.clip(height * _F(1.1), 0, 1))
    tint = _F(0.88) + _F(0.24) * fractal_noise(size, 3, 3, seed, 17, octaves=2)
    return rgb * (tint * _emboss(height, 3.0))


def _bark_conifer(size, u, v, seed):
    """Red-brown bark broken into irregular scaly plates by dark fissures."""
    wx = fractal_noise(size, 4, 4, seed, 20, octaves=2) - _F(0.5)
    wy = fractal_noise(size, 4, 4, seed, 21, octaves=2) - _F(0.5)
    cx, cy = 7, 3   # plates taller than wide, as on pine
    f1, f2, plate = _voronoi(u * _F(cx) + wx * _F(1.2), v * _F(cy) + wy * _F(0.8), cx, cy, seed, 22)
    width = _F(0.08) + _F(0.16) * fractal_noise(size, 5, 5, seed, 23, octaves=2)
    crack = _smoothstep(0.0, 1.0, (f2 - f1) / width)
    # Plates peel in layered scales: terracing a noise field into a few
    # levels gives their stepped edges.
    flake = fractal_noise(size, 6, 24, seed, 24, octaves=2) * _F(0.8) + _F(0.4) * plate
    steps = np.floor(flake * _F(3)) * _F(1 / 3)
    rough = fractal_noise(size, 32, 32, seed, 25, octaves=2)
    height = crack * (_F(0.5) + _F(0.35) * steps + _F(0.25) * rough)
    rgb = _mix((30, 18, 14), (128, 70, 48), crack)
    rgb = _mix(rgb, (176, 100, 66), crack * _smoothstep(0.4, 0.8, steps) * _F(0.8))  # fresh under-bark
    weathered = _smoothstep(0.6, 0.9, fractal_noise(size, 3, 3, seed, 26, octaves=2))
    rgb = _mix(rgb, (120, 100, 90), crack * weathered * _F(0.6))
    shade = (_F(0.85) + _F(0.25) * plate) * (_F(0.88) + _F(0.24) * rough)
    return rgb * (shade * _emboss(height, 2.2))


def _bark_birch(size, u, v, seed):
    """Near-white bark with dark horizontal lenticels and a few black patches."""
    tone = fractal_noise(size, 4, 6, seed, 30, octaves=4)
    rgb = _mix((196, 192, 184), (238, 236, 230), tone)
    # Faint warm bands where the papery outer layer has peeled.
    peel = _smoothstep(0.62, 0.75, fractal_noise(size, 3, 10, seed, 31, octaves=3))
    rgb = _mix(rgb, (216, 192, 172), peel * _F(0.6))
    # Lenticels: noise far finer along v than around u gives short horizontal dashes.
    dash = _smoothstep(0.74, 0.84, _grid_noise(size, 7, min(56, size), seed, 32))
    dash *= _smoothstep(0.3, 0.5, tone)
    rgb = _mix(rgb, (66, 58, 54), dash * _F(0.9))
    # Black patches, wider around than along, as where old branches fell off.
    patch = _smoothstep(0.70, 0.74, fractal_noise(size, 3, 5, seed, 33, octaves=4))
    rgb = _mix(rgb, (26, 24, 23), patch)
    grain = _grid_noise(size, min(64, size), min(64, size), seed, 34)
    return rgb * (_F(0.96) + _F(0.08) * grain)


def _bark_shrub(size, u, v, seed):
    """Mid brown, finer and smoother than tree bark: shallow striations, lenticels."""
    warp = fractal_noise(size, 3, 3, seed, 40, octaves=3) - _F(0.5)
    phase = u * _F(20) + warp * _F(2.0)
    across = np.abs(phase - np.floor(phase) - _F(0.5)) * 2
    width = _F(0.5) + _F(0.4) * fractal_noise(size, 8, 4, seed, 41, octaves=2)
    ridge = 1 - _smoothstep(0.0, 1.0, (across - width) * _F(1 / 0.4) + _F(0.5))
    fine = fractal_noise(size, 32, 8, seed, 42, octaves=2)
    height = _F(0.55) * ridge + _F(0.45) * fine
    rgb = _mix((78, 57, 41), (138, 104, 76), height)
    # Small pale lenticels: short horizontal dashes, as on young stems.
    dash = _grid_noise(size, min(16, size), min(64, size), seed, 43)
    rgb = _mix(rgb, (170, 148, 118), _smoothstep(0.85, 0.92, dash) * _F(0.8))
    tint = _F(0.9) + _F(0.2) * fractal_noise(size, 3, 3, seed, 44, octaves=2)
    return rgb * (tint * _emboss(height, 1.2))


def _bark_green(size, u, v, seed):
    """Green stem (fern stalks, grass): fine longitudinal ribs, little else."""
    rib = _grid_noise(size, min(40, size), 2, seed, 50)
    tone = fractal_noise(size, 3, 4, seed, 51, octaves=3)
    rgb = _mix((66, 104, 40), (112, 150, 66), _F(0.55) * tone + _F(0.45) * rib)
    speck = _grid_noise(size, min(64, size), min(64, size), seed, 52)
    return rgb * (_F(0.95) + _F(0.1) * speck)


_BARK = {
    "oak": _bark_oak,
    "conifer": _bark_conifer,
    "birch": _bark_birch,
    "shrub": _bark_shrub,
    "green": _bark_green,
}


def bark_texture(kind: str, seed: int = 0, size: int = 256) -> np.ndarray:
    """Bark of ``kind`` (one of ``BARK_KINDS``), RGBA uint8 (size, size, 4).

    Columns (u) run around the branch, rows (v) along it; the texture tiles in
    both directions and its alpha is 255 everywhere.
    """
    if kind not in _BARK:
        raise ValueError(f"unknown bark kind {kind!r}; expected one of {BARK_KINDS}")
    size = _check_size(size)
    seed = _check_seed(seed)
    u, v = _uv(size)
    return _to_uint8(_BARK[kind](size, u, v, seed), None)
