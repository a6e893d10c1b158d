"""The geometry-to-billboard crossfade (paper, sec. 4, Fig. 4 a-f).

Across the transition band a plant goes through six states: state 0 is the
full geometry with the billboards' alpha test at 1.0 (invisible); each later
state drops the alpha threshold by 0.1 and removes a fifth of the leaves;
state 5 is the billboard cloud alone at threshold 0.5. Leaves leave in a
fixed per-leaf order (their rank), so a plant never flickers as it moves
through the band; bark stays until the last state.
"""
from __future__ import annotations

import numpy as np

THRESHOLDS = (1.0, 0.9, 0.8, 0.7, 0.6, 0.5)
N_STATES = len(THRESHOLDS)


def fade_ranks(model, seed: int = 0) -> np.ndarray:
    """(V,) float32 rank per vertex: 0 for bark, (0, 1] for leaves.

    A vertex is drawn while its rank <= the state's keep fraction. Each leaf
    (its vertices) gets one rank from a seeded permutation of the leaf
    triangles; a vertex shared by several leaves keeps the smallest.
    """
    ranks = np.zeros(len(model.positions), np.float32)
    leaf = np.flatnonzero(model.leaf_mask)
    if len(leaf) == 0:
        return ranks
    rng = np.random.default_rng(seed)
    # Both triangles of a leaf quad are consecutive; give a pair one rank.
    group = np.arange(len(leaf)) // 2
    order = rng.permutation(group.max() + 1)
    tri_rank = (order[group] + 1).astype(np.float64) / (group.max() + 1)
    ranks_full = np.full(len(model.positions), np.inf)
    np.minimum.at(ranks_full, model.triangles[leaf].reshape(-1), np.repeat(tri_rank, 3))
    touched = np.isfinite(ranks_full)
    ranks[touched] = ranks_full[touched]
    return ranks


def band_state(distance: np.ndarray, near: float, band: float) -> np.ndarray:
    """(N,) int state 0..5 for distances; < near gives 0, >= near + band gives 5."""
    if band <= 0 or near < 0:
        raise ValueError(f"need near >= 0 and band > 0, got near={near}, band={band}")
    # State k covers t in ((k - 1) / 5, k / 5]: the band's start is state 0, its end state 5.
    t = (np.asarray(distance, np.float64) - near) / band
    return np.clip(np.ceil(t * (N_STATES - 1) - 1e-9), 0, N_STATES - 1).astype(np.int64)


def keep_fraction(state: np.ndarray) -> np.ndarray:
    """Fraction of the leaves still drawn as geometry in each state (1 ... 0)."""
    return 1.0 - np.asarray(state, np.float64) / (N_STATES - 1)


def alpha_threshold(state: np.ndarray) -> np.ndarray:
    """The billboards' alpha-test threshold in each state (1.0 ... 0.5)."""
    return np.asarray(THRESHOLDS)[np.asarray(state)]


def _switches(switch_px) -> np.ndarray:
    """(K,) float64 switch heights, checked positive and decreasing."""
    s = np.asarray(switch_px, np.float64).reshape(-1)
    if s.size and (np.any(s <= 0) or np.any(np.diff(s) >= 0)):
        raise ValueError(f"switch_px {switch_px!r} must be positive and decreasing")
    return s


def cloud_levels(height_px, switch_px, fade: float = 0.2) -> tuple[np.ndarray, np.ndarray]:
    """Level of each plant in its cloud LOD chain, from its projected height in pixels.

    height_px (N,); ``switch_px`` the decreasing heights (K,) at which level i gives way
    to level i + 1 (so K + 1 levels). Around each switch, over heights within a factor
    (1 + fade) either side, a plant crossfades: it is drawn with level L at alpha
    threshold 0.5 + f / 2 and with level L + 1 at 1 - f / 2, the same dithered crossfade
    as the geometry-to-billboard band, so a level change never pops. Returns (level (N,)
    int, f (N,) float in [0, 1)), f = 0 outside the bands.
    """
    h = np.maximum(np.asarray(height_px, np.float64), 1e-6)
    s = _switches(switch_px)
    if not 0 < fade < 1:
        raise ValueError(f"fade {fade!r} must be in (0, 1)")
    if s.size and np.any(s[1:] * (1 + fade) > s[:-1] / (1 + fade)):
        raise ValueError(f"switch_px {switch_px!r} are closer than their fade bands (factor {1 + fade})")
    w = np.log1p(fade)
    c = np.clip((np.log(s[None, :]) + w - np.log(h[:, None])) / (2 * w), 0.0, 1.0).sum(axis=1) if s.size \
        else np.zeros(len(h))
    level = np.minimum(np.floor(c + 1e-12), s.size).astype(np.int64)
    return level, np.where(level < s.size, c - level, 0.0)


def timed_cloud_levels(height_px, switch_px, hysteresis: float, duration: float, now: float,
                       level, prev, since) -> tuple[np.ndarray, np.ndarray, tuple]:
    """Chain levels that change with the plant's projected height and crossfade over time.

    A crossfade by size draws every plant within its band twice, each at a dithered share,
    however still the camera; on a CPU rasteriser both pay nearly full price (forest-1000: 56 % of
    the 16-billboard plants of a frame). Here a plant keeps its level until its height leaves that
    level's range by the factor ``hysteresis`` (level L spans ``switch_px[L]`` to
    ``switch_px[L - 1]``), then fades to the new one over ``duration`` seconds, drawn with both at
    complementary thresholds as :func:`cloud_levels` draws them; a still camera draws each plant once.

    height_px (N,); ``level``, ``prev`` (N,) int (-1: not seen yet, which takes its level at once),
    ``since`` (N,) float, when the last change began (seconds, the clock of ``now``). A change
    back before a fade ends continues from where it was; a jump of more than one level (the
    camera moved far between frames) is made at once. Returns (lo (N,) int, f (N,) float in
    [0, 1): drawn with level lo at threshold 0.5 + f / 2 and lo + 1 at 1 - f / 2, and the new
    (level, prev, since)).
    """
    h = np.asarray(height_px, np.float64)
    s = _switches(switch_px)
    if not hysteresis >= 0:
        raise ValueError(f"hysteresis {hysteresis!r} must be >= 0")
    if not duration > 0:
        raise ValueError(f"duration {duration!r} must be > 0 (seconds)")
    cur, prev, since = (np.asarray(level, np.int64), np.asarray(prev, np.int64), np.asarray(since, np.float64))
    k = s.size
    target = (h[:, None] < s[None, :]).sum(axis=1) if k else np.zeros(len(h), np.int64)
    edges = np.concatenate([[np.inf], s, [0.0]])       # level L spans edges[L + 1] .. edges[L]
    c = np.clip(cur, 0, k)
    keep = (cur >= 0) & (h <= edges[c] * (1 + hysteresis)) & (h >= edges[c + 1] / (1 + hysteresis))
    new = np.where(keep, cur, target)
    changed = new != cur
    t_cur = np.clip((now - since) / duration, 0.0, 1.0)
    step = changed & (cur >= 0) & (np.abs(new - cur) == 1)
    back = step & (new == prev) & (t_cur < 1.0)         # turned round mid-fade: continue from there
    since = np.where(step, np.where(back, now - (1.0 - t_cur) * duration, now), np.where(changed, -np.inf, since))
    prev = np.where(changed, np.where(step, cur, new), prev)
    t = np.clip((now - since) / duration, 0.0, 1.0)
    fading = (t < 1.0) & (prev != new)
    lo = np.where(fading, np.minimum(prev, new), new)
    f = np.where(fading, np.where(new > prev, t, 1.0 - t), 0.0)
    return lo, f, (new, prev, since)
