"""Where a tile's plants give way to its slices: a cut around the eye that follows it in steps.

A base tile that meets the slice band comes as its plants and its slices (``Selection.sliced``).
By distance, each plant fades out and each slice fragment fades in over the band (``slice_fade``
x the boundary, 10 m at 1024 x 768): every plant in it is drawn whole beside its slices, whatever
the camera does, and on a CPU rasteriser a dithered share costs nearly a full draw. In time, the
cut is a sphere of the boundary's radius about a centre that stays put until the eye has moved
half a ``step`` from it and the last fade has ended (or a whole step); then the centre moves to the
eye and what lies between the old sphere and the new one crossfades over ``duration`` seconds
(sooner, as the eye moves on: the fade is done by the time the eye is ``step`` from the new centre,
so the next can begin). A still camera draws each point once, as plant or as slice; in flight only
the shell between two spheres about a step apart fades. Every centre with a weight stays within
two steps of the eye (:data:`JUMP_STEPS`), inside the band the server streams both for.

Pure data and numpy; the scene keeps the state, the billboard shader evaluates :meth:`SliceCut.share`
per slice fragment (``slice_ramp``, ``slice_old``, ``slice_new`` in ``billboard.frag``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SliceCut:
    """The slices' share at a point p: ``(1 - t) ramp(|p - old|) + t ramp(|p - new|)`` with
    ``ramp(d) = clip((d - start) / width, 0, 1)`` (a step at ``start`` when ``width`` is 0); the
    plants' share is one minus it."""

    start: float
    width: float
    old: tuple
    new: tuple
    t: float = 1.0

    def __post_init__(self):
        for name in ("start", "width", "t"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"{name} {v!r} must be finite")
        if self.width < 0 or not 0.0 <= self.t <= 1.0:
            raise ValueError(f"need width >= 0 and t in [0, 1], got width={self.width!r}, t={self.t!r}")
        for name in ("old", "new"):
            c = tuple(float(v) for v in getattr(self, name))
            if len(c) != 3 or not all(math.isfinite(v) for v in c):
                raise ValueError(f"{name} {getattr(self, name)!r} must be a finite (3,) point")
            object.__setattr__(self, name, c)

    @classmethod
    def by_distance(cls, eye, start: float, width: float) -> "SliceCut":
        """The ramp centred on the eye itself: the crossfade by distance."""
        return cls(float(start), float(width), tuple(eye), tuple(eye), 1.0)

    def ramp(self, distance) -> np.ndarray:
        """(N,) ramp of (N,) distances."""
        d = np.asarray(distance, np.float64)
        if self.width <= 0:
            return (d > self.start).astype(np.float64)
        return np.clip((d - self.start) / self.width, 0.0, 1.0)

    def share(self, points) -> np.ndarray:
        """(N,) slices' share at (N, 3) ``points`` (0: plants only, 1: slices only)."""
        p = np.asarray(points, np.float64).reshape(-1, 3)
        near = self.ramp(np.linalg.norm(p - np.asarray(self.new), axis=1))
        if self.t >= 1.0:
            return near
        return (1.0 - self.t) * self.ramp(np.linalg.norm(p - np.asarray(self.old), axis=1)) + self.t * near


# The centre follows once the eye is FOLLOW_AT steps from it and the last fade has ended, or a
# full step from it (which ends the fade); a fade's old centre counts for nothing once the eye is
# JUMP_STEPS steps from it, and an eye that far from the new one (a jump) takes the cut at once. So
# every centre with a weight lies within JUMP_STEPS steps of the eye: cut_step is the band's half
# depth over JUMP_STEPS, so that they stay inside the band the server streams both for.
FOLLOW_AT = 0.5
JUMP_STEPS = 2.0


def cut_step(lod, focal_px: float, tile_size: float) -> float:
    """How far (m) the eye moves before the cut in time follows it, for a
    :class:`shared.world.tiles.LodConfig`: half its slice band's depth over :data:`JUMP_STEPS`."""
    lo, hi = lod.slice_band(focal_px, tile_size)
    return (hi - lo) / 2.0 / JUMP_STEPS


def follow_eye(state, eye, radius: float, step: float, duration: float, now: float) -> tuple[SliceCut, tuple]:
    """This frame's cut in time, and the state for the next (``state`` None on the first frame).

    ``radius`` (m) the cut's (the slice boundary), ``step`` (m) how far the eye moves before the
    centre follows (:data:`FOLLOW_AT` of it once a fade has ended), ``duration`` (s) the longest a
    fade takes; ``now`` seconds on any steady clock (one that goes back shifts the fade with it).
    ``state`` is (old, new, since, last now).
    """
    if not (math.isfinite(radius) and radius > 0 and math.isfinite(step) and step > 0):
        raise ValueError(f"need radius > 0 and step > 0, got radius={radius!r}, step={step!r}")
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration {duration!r} must be > 0 (seconds)")
    eye = np.asarray(eye, np.float64).reshape(3)
    if state is None or np.linalg.norm(eye - state[1]) > JUMP_STEPS * step:
        old = new = eye
        since = -math.inf
    else:
        old, new, since, last = state
        if now < last:   # another caller's clock, behind: the fade keeps its progress
            since -= last - now
    moved = float(np.linalg.norm(eye - new))
    t = min(1.0, max((now - since) / duration, moved / step))
    if np.linalg.norm(eye - old) > JUMP_STEPS * step:
        t = 1.0          # the old sphere is too far behind to be streamed: its part is over
    if t >= 1.0 and moved > FOLLOW_AT * step:   # the last fade is over and the eye has gone on: the next
        old, new, since = new, eye, now
        t = 0.0
    cut = SliceCut(float(radius), 0.0, tuple(old), tuple(new), float(t))
    return cut, (np.array(old), np.array(new), since, now)


def across_x(normals) -> np.ndarray:
    """(N,) bool: which of the slices' billboards, of (N, 3) ``normals``, are the set of slabs
    across x (their normal along x); the others are across z."""
    n = np.abs(np.asarray(normals, np.float64).reshape(-1, 3))
    return n[:, 0] >= n[:, 2]


def on_slabs(pos: np.ndarray, height: np.ndarray, eye, slices: list, tile_of: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) where (N, 3) plants at ``pos`` of ``height`` (N,) stand in their tile's slices, for the
    slice cut: the middle of the crown, moved along the set that faces the eye (x or z) onto the
    plane of the slab that holds it. A slice texel lies on its slab's plane at its leaf's height, up
    to half a slab (8 m for a 50 m tile) from the leaf: tested at its own base a plant just inside
    the cut would show twice, one just beyond it not at all. ``slices``: a BillboardCloud (None:
    the plants where they stand) per tile, ``tile_of`` (N,) each plant's tile (default: all the first)."""
    p = np.asarray(pos, np.float64).copy()
    p[:, 1] += 0.5 * np.asarray(height, np.float64)
    eye = np.asarray(eye, np.float64)
    tile_of = np.zeros(len(p), np.int64) if tile_of is None else np.asarray(tile_of)
    facing_x = np.abs(eye[0] - p[:, 0]) >= np.abs(eye[2] - p[:, 2])   # the set across x faces the eye
    for i in np.unique(tile_of):
        cloud = slices[i]
        if cloud is None or getattr(cloud, "corners", None) is None or not len(cloud.corners):
            continue
        centres = np.asarray(cloud.corners, np.float64).mean(axis=1)
        x_set = across_x(cloud.normals)
        mine = tile_of == i
        for axis, planes, sel in ((0, centres[x_set, 0], mine & facing_x), (2, centres[~x_set, 2], mine & ~facing_x)):
            if len(planes) and sel.any():   # the nearest of a set's few planes
                v = p[sel, axis]
                p[sel, axis] = planes[np.argmin(np.abs(v[:, None] - planes[None, :]), axis=1)]
    return p
