"""Oriented bounding boxes for point clusters (paper section 2.1).

The billboard-cloud builder puts a box round every cluster of vertices and
picks its billboards from the box's shape (one billboard for a flat box,
three crossed ones for a chunky box). The paper first fitted a least-squares
*regression plane* and built the box on it; the visual results were poor, so
it switched to a box of (near) minimal volume found by *jittering* an initial
box in small rotation steps. This module has all three:

:func:`principal_axes_box`
    PCA axes of the points, tight extents along them (the jitter's start).
:func:`regression_plane_box`
    The paper's first try, kept as the comparison baseline: the total
    least-squares plane (normal = smallest-variance direction) is the box's
    base; the two in-plane axes are the minimum-area rectangle of the points
    projected onto that plane. (Taking the in-plane *principal* axes instead
    would reproduce the PCA box exactly, because the plane's 2D principal
    directions are the other two 3D eigenvectors.) It is the smallest box
    that lies flush with the regression plane.
:func:`minimum_volume_box`
    Starts from the PCA box and rotates it about its own three axes by
    +-``step`` (all six candidates evaluated in one vectorised pass, the best
    one that lowers the volume is taken); when none lowers it the step is
    halved, down to ``min_step_deg`` (32 degrees down to 0.25 by default).
    Also run from the PCA frame turned 45 degrees about each axis; the
    smallest result wins. Works on the convex-hull vertices of the points,
    so big clusters cost little more than small ones.
:func:`fit_boxes`
    One box per label, with the per-cluster work batched: PCA for all
    clusters at once and the jitter run on all clusters together as one
    (K, 6, H, 3) array per iteration.

Shapes: N points, K clusters, H (padded) hull vertices per cluster.
Every box is an :class:`OrientedBox` whose ``axes`` rows are a right-handed
orthonormal frame, ordered so that ``half_extents`` is non-increasing.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

try:  # scipy >= 1.8 exports it at the top of scipy.spatial
    from scipy.spatial import QhullError
except ImportError:  # pragma: no cover
    from scipy.spatial.qhull import QhullError

__all__ = [
    "OrientedBox",
    "principal_axes_box",
    "regression_plane_box",
    "minimum_volume_box",
    "fit_boxes",
    "METHODS",
]

METHODS = ("jitter", "pca", "regression")

# A cluster whose thinnest PCA extent is below this fraction of its largest
# is treated as planar: its volume is round-off, so it gets the exact
# minimum-area rectangle in its plane instead of the volume jitter.
PLANAR_RTOL = 1e-9

# Jitter defaults (see minimum_volume_box).
STEP_DEG = 32.0
MIN_STEP_DEG = 0.25
MAX_ITER = 500
N_STARTS = 4

def _turn(axis: int, deg: float) -> np.ndarray:
    j, k = ((1, 2), (2, 0), (0, 1))[axis]
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    m = np.eye(3)
    m[j, j] = m[k, k] = c
    m[j, k], m[k, j] = s, -s
    return m


# Start frames of the multi-start jitter, as local turns of the PCA frame: the
# PCA frame itself, then turned 45 degrees about each of its axes.
_START_TURNS = np.stack([np.eye(3), _turn(0, 45.0), _turn(1, 45.0), _turn(2, 45.0)])

# Six local rotations: about box axis i, by +step and -step.
_PAIRS = ((1, 2), (2, 0), (0, 1))  # rotating about axis i mixes coordinates (j, k)


# ---- input checks -------------------------------------------------------------
def _as_points(points, name: str = "points") -> np.ndarray:
    """``points`` as a float64 (N, 3) array with N >= 1 and finite values, else ValueError."""
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be an (N, 3) array of numbers: {exc}") from None
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3), got shape {p.shape}")
    if len(p) < 1:
        raise ValueError(f"{name} must hold at least 1 point, got {len(p)}")
    bad = ~np.isfinite(p)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise ValueError(f"{name} must be finite, but {name}[{r}, {c}] is {p[r, c]} "
                         f"({int(bad.any(axis=1).sum())} bad rows)")
    return p


def _as_vec(value, name: str, shape: tuple) -> np.ndarray:
    a = np.array(value, dtype=np.float64)  # a private copy
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    a.setflags(write=False)
    return a


# ---- the box -------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class OrientedBox:
    """A box ``center + sum_i t_i * axes[i]`` with ``|t_i| <= half_extents[i]``.

    center       (3,)   float64, world position of the box centre
    axes         (3, 3) float64, rows are the box's unit axes: orthonormal,
                        right-handed (``axes[0] x axes[1] = axes[2]``)
    half_extents (3,)   float64, half side lengths, ``[0] >= [1] >= [2] >= 0``

    The constructor checks these invariants (ValueError); use
    :meth:`from_frame` to build a box from axes in any order or handedness.
    Arrays are read-only copies.
    """

    center: np.ndarray
    axes: np.ndarray
    half_extents: np.ndarray

    def __post_init__(self):
        c = _as_vec(self.center, "center", (3,))
        a = _as_vec(self.axes, "axes", (3, 3))
        h = _as_vec(self.half_extents, "half_extents", (3,))
        err = np.abs(a @ a.T - np.eye(3)).max()
        if err > 1e-6:
            raise ValueError(f"axes rows must be orthonormal, |A A^T - I| = {err:.3g}")
        det = np.linalg.det(a)
        if det < 0:
            raise ValueError(f"axes must be right-handed, det(axes) = {det:.6g}")
        if np.any(h < 0):
            raise ValueError(f"half_extents must be >= 0, got {h.tolist()}")
        if not (h[0] >= h[1] >= h[2]):
            raise ValueError(f"half_extents must be sorted largest first, got {h.tolist()}")
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "axes", a)
        object.__setattr__(self, "half_extents", h)

    @classmethod
    def from_frame(cls, center, axes, half_extents) -> "OrientedBox":
        """Sort ``half_extents`` (3,) largest first, reorder ``axes`` (3, 3) rows to
        match and flip the last axis if the frame is left-handed."""
        axes = np.asarray(axes, dtype=np.float64)
        half = np.asarray(half_extents, dtype=np.float64)
        order = np.argsort(-half, kind="stable")
        axes = axes[order].copy()
        if np.linalg.det(axes) < 0:
            axes[2] = -axes[2]
        return cls(center, axes, half[order])

    # ---- measures ----
    @property
    def extents(self) -> np.ndarray:
        """(3,) full side lengths, largest first."""
        return 2.0 * self.half_extents

    @property
    def volume(self) -> float:
        return float(np.prod(self.extents))

    @property
    def area(self) -> float:
        """Surface area (the tie-break for flat boxes)."""
        e = self.extents
        return float(2.0 * (e[0] * e[1] + e[1] * e[2] + e[0] * e[2]))

    @property
    def flatness(self) -> float:
        """``extents[2] / extents[1]``: smallest side over the middle one, in [0, 1].

        Near 0 for a leaf-like box (one billboard), near 1 for a chunky box
        (three crossed billboards). 0 when the middle side is 0 (a segment or
        a point).
        """
        e = self.extents
        return float(e[2] / e[1]) if e[1] > 0 else 0.0

    # ---- geometry ----
    def corners(self) -> np.ndarray:
        """(8, 3) corner positions; corner ``i`` has sign ``-1`` on axis ``b`` where bit ``b`` of ``i`` is 0."""
        bits = (np.arange(8)[:, None] >> np.arange(3)) & 1          # (8, 3)
        signs = 2.0 * bits - 1.0
        return self.center + (signs * self.half_extents) @ self.axes

    def to_local(self, points) -> np.ndarray:
        """(N, 3) world points -> (N, 3) coordinates along ``axes`` about ``center``."""
        p = _as_points(points)
        return (p - self.center) @ self.axes.T

    def to_world(self, local) -> np.ndarray:
        """(N, 3) box coordinates -> (N, 3) world points (inverse of :meth:`to_local`)."""
        q = _as_points(local, "local")
        return q @ self.axes + self.center

    def contains(self, points, tol: float = 1e-6) -> np.ndarray:
        """(N,) bool: is each of the (N, 3) ``points`` inside the box grown by ``tol``
        (an absolute distance in the points' units) on every side."""
        if not np.isfinite(tol) or tol < 0:
            raise ValueError(f"tol must be a finite number >= 0, got {tol}")
        q = self.to_local(points)
        return np.all(np.abs(q) <= self.half_extents + tol, axis=1)

    def __repr__(self) -> str:
        e = ", ".join(f"{x:.4g}" for x in self.extents)
        c = ", ".join(f"{x:.4g}" for x in self.center)
        return f"OrientedBox(center=({c}), extents=({e}), volume={self.volume:.4g})"


# ---- building blocks ------------------------------------------------------------
def _right_handed(frames: np.ndarray) -> np.ndarray:
    """(K, 3, 3) frames with the last row flipped where det < 0 (in place)."""
    neg = np.linalg.det(frames) < 0
    frames[neg, 2] *= -1.0
    return frames


def _variance_frames(cov: np.ndarray) -> np.ndarray:
    """(K, 3, 3) covariances -> (K, 3, 3) right-handed frames, rows by descending variance."""
    _, vec = np.linalg.eigh(cov)                  # columns, ascending eigenvalue
    frames = np.ascontiguousarray(np.swapaxes(vec, 1, 2)[:, ::-1])
    return _right_handed(frames)


def _hull_vertices(points: np.ndarray) -> np.ndarray:
    """(H, 3) convex-hull vertices of (N, 3) ``points``; the (unique) points themselves
    when qhull cannot build a 3D hull (fewer than 4 points, coplanar, collinear)."""
    if len(points) > 4:
        try:
            return points[ConvexHull(points).vertices]
        except (QhullError, ValueError):
            pass
    return np.unique(points, axis=0)


def _min_area_angle(xy: np.ndarray) -> tuple[float, float]:
    """(cos, sin) of the rotation whose axes bound (M, 2) ``xy`` in a minimum-area rectangle.

    Rotating calipers: the optimum has a side flush with a 2D hull edge, so
    every hull edge direction is tried (plus the current axes, so the result
    is never worse than no rotation). Ties on zero area (collinear points)
    fall back to the shorter perimeter.
    """
    pts = xy
    if len(xy) > 3:
        try:
            pts = xy[ConvexHull(xy).vertices]
        except (QhullError, ValueError):
            pts = xy
    if len(pts) < 2:
        return 1.0, 0.0
    edges = np.concatenate([pts[1:], pts[:1]]) - pts if len(pts) > 2 else pts[1:] - pts[:1]  # np.roll, 5x faster here
    length = np.linalg.norm(edges, axis=1)
    u = edges[length > 0] / length[length > 0, None]
    u = np.vstack([[1.0, 0.0], u])                                   # (E, 2)
    v = np.stack([-u[:, 1], u[:, 0]], axis=1)
    a, b = u @ pts.T, v @ pts.T                                      # (E, M)
    wa, wb = a.max(1) - a.min(1), b.max(1) - b.min(1)
    area, perim = wa * wb, wa + wb
    best = np.lexsort((perim, area))[0]
    if not (area[best] < area[0] or (area[best] == area[0] and perim[best] < perim[0])):
        best = 0
    return float(u[best, 0]), float(u[best, 1])


def _in_plane_min_rect(points: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Rotate rows 0 and 1 of ``frame`` (3, 3) about row 2 (kept bit for bit) so the
    (N, 3) ``points`` projected on the plane get a minimum-area rectangle."""
    q = (points - points.mean(axis=0)) @ frame[:2].T
    size = np.abs(q).max()
    c, s = _min_area_angle(q / size if size > 0 else q)   # unit size: no under/overflow
    out = frame.copy()
    out[0] = c * frame[0] + s * frame[1]
    out[1] = -s * frame[0] + c * frame[1]
    return out


def _rotation_templates():
    """(6, 3, 3) constant, cos and sin parts of the six local rotations (see _local_rotations)."""
    const, cos, sin = np.zeros((3, 6, 3, 3))
    for i, (j, k) in enumerate(_PAIRS):
        for n, sgn in enumerate((1.0, -1.0)):
            r = 2 * i + n
            const[r, i, i] = 1.0
            cos[r, j, j] = cos[r, k, k] = 1.0
            sin[r, j, k], sin[r, k, j] = sgn, -sgn
    return const, cos, sin


_ROT_CONST, _ROT_COS, _ROT_SIN = _rotation_templates()


def _local_rotations(c: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(A,) cos/sin -> (A, 6, 3, 3) rotations about local axes 0, 1, 2 by +angle and -angle
    (candidate ``2 i`` turns about axis ``i`` by +angle, ``2 i + 1`` by -angle)."""
    return _ROT_CONST + c[:, None, None, None] * _ROT_COS + s[:, None, None, None] * _ROT_SIN


def _measures(ext: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., 3) extents -> volume (...), half surface area (...)."""
    vol = ext[..., 0] * ext[..., 1] * ext[..., 2]
    area = ext[..., 0] * ext[..., 1] + ext[..., 1] * ext[..., 2] + ext[..., 0] * ext[..., 2]
    return vol, area


def _jitter(q: np.ndarray, step_deg: float, min_step_deg: float, max_iter: int):
    """Batched rotation jitter.

    q (K, H, 3) hull vertices of K clusters in their start frames (pad a short
    cluster by repeating one of its vertices: max - min is unchanged).
    Returns ``rot`` (K, 3, 3), the local rotation to apply to the start frame
    (new frame = rot @ frame), ``step`` (K,) the final step in degrees (the
    step at which no candidate lowered the box any more, or the step in use
    when ``max_iter`` ran out), ``iters`` (K,) iterations used, and the final
    hull-box ``volume`` (K,) and half surface ``area`` (K,).

    A candidate wins when it lowers (volume, area) lexicographically: lower
    volume, or equal volume and lower area, so exactly flat clusters (volume
    0) still shrink their rectangle. The volume therefore never increases.
    """
    q = q.copy()
    k = len(q)
    rot = np.broadcast_to(np.eye(3), (k, 3, 3)).copy()
    vol, area = _measures(q.max(axis=1) - q.min(axis=1))
    step = np.full(k, float(step_deg))
    iters = np.zeros(k, dtype=np.int64)
    active = np.arange(k)
    while active.size:
        rad = np.radians(step[active])
        m = _local_rotations(np.cos(rad), np.sin(rad))             # (A, 6, 3, 3)
        cand = m @ np.swapaxes(q[active], 1, 2)[:, None]           # (A, 6, 3, H)
        ext = cand.max(axis=3) - cand.min(axis=3)                  # (A, 6, 3)
        cv, ca = _measures(ext)                                    # (A, 6)
        v0, a0 = vol[active, None], area[active, None]
        better = (cv < v0) | ((cv == v0) & (ca < a0))
        # best improving candidate: least volume, then least area
        score_v = np.where(better, cv, np.inf)
        vmin = score_v.min(axis=1, keepdims=True)
        score_a = np.where(better & (score_v == vmin), ca, np.inf)
        pick = score_a.argmin(axis=1)
        ok = better.any(axis=1)
        iters[active] += 1
        if ok.any():
            idx, rows = active[ok], np.flatnonzero(ok)
            p = pick[ok]
            q[idx] = np.swapaxes(cand[rows, p], 1, 2)
            rot[idx] = m[rows, p] @ rot[idx]
            vol[idx], area[idx] = cv[rows, p], ca[rows, p]
        fail = active[~ok]
        step[fail] *= 0.5
        done = (step[active] < min_step_deg) | (iters[active] >= max_iter)
        # a cluster that stopped by shrinking reports the last step it tried
        step[fail[(step[fail] < min_step_deg)]] *= 2.0
        active = active[~done]
    return rot, step, iters, vol, area


def _orthonormalize(frames: np.ndarray) -> np.ndarray:
    """(K, 3, 3) nearly orthonormal frames -> nearest rotations (polar factor)."""
    u, _, vt = np.linalg.svd(frames)
    return _right_handed(u @ vt)


def _check_steps(step_deg: float, min_step_deg: float, max_iter: int, n_starts: int) -> None:
    if not (np.isfinite(step_deg) and step_deg > 0):
        raise ValueError(f"step_deg must be a finite number > 0, got {step_deg}")
    if not (np.isfinite(min_step_deg) and 0 < min_step_deg <= step_deg):
        raise ValueError(f"min_step_deg must be in (0, step_deg={step_deg}], got {min_step_deg}")
    if int(max_iter) != max_iter or max_iter < 1:
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter}")
    if n_starts not in range(1, len(_START_TURNS) + 1):
        raise ValueError(f"n_starts must be an integer in 1..{len(_START_TURNS)}, got {n_starts}")


# ---- public single-cluster API -------------------------------------------------
def principal_axes_box(points) -> OrientedBox:
    """Box along the principal axes of (N, 3) ``points``, tight along each axis.

    Axes are the covariance eigenvectors; the box then orders them by its
    own extents (largest first), which need not be the variance order.
    """
    p = _as_points(points)
    one, n = np.array([0]), np.array([len(p)])
    mu, frames = _pca_frames_batched(p, one, n)
    return _boxes_batched(p, one, n, mu, frames)[0][0]


def regression_plane_box(points) -> OrientedBox:
    """The paper's first try: a box based on the least-squares regression plane.

    The plane through the centroid minimising the summed squared distances
    of the (N, 3) ``points`` has the smallest-variance direction as normal;
    the box's other two axes are the minimum-area rectangle of the points
    projected onto that plane (rotating calipers). The normal is fixed, so
    this is the smallest box lying flush with the regression plane; it is
    never larger than :func:`principal_axes_box` (whose in-plane axes are
    one of the candidates) and usually larger than :func:`minimum_volume_box`.
    """
    p = _as_points(points)
    one, n = np.array([0]), np.array([len(p)])
    mu, frames = _pca_frames_batched(p, one, n)
    frames[0] = _in_plane_min_rect(p, frames[0])
    return _boxes_batched(p, one, n, mu, frames)[0][0]


def minimum_volume_box(points, step_deg: float = STEP_DEG, min_step_deg: float = MIN_STEP_DEG,
                       max_iter: int = MAX_ITER, n_starts: int = N_STARTS, return_info: bool = False):
    """Near-minimum-volume box of (N, 3) ``points`` by jittering the PCA box.

    Starting from :func:`principal_axes_box`, each iteration tries rotating
    the box by ``+-step`` about each of its three current axes (six
    candidates, evaluated at once on the convex-hull vertices as a
    (6, 3, H) array) and takes the candidate with the least volume if that
    is lower than the current one (ties on volume, e.g. exactly flat
    clusters, go to the lower surface area). When no candidate is lower the
    step is halved; the search ends when the step would drop below
    ``min_step_deg`` or after ``max_iter`` iterations.

    Defaults: the first step is coarse (``STEP_DEG`` = 32 degrees, to step
    over shallow local minima) and the search stops once ``MIN_STEP_DEG`` =
    0.25 degrees fails, i.e. the final step is finer than the paper's one
    degree. ``n_starts`` (1..4, default 4) runs the same jitter from the PCA
    frame and from the PCA frame turned 45 degrees about each of its three
    axes, and keeps the smallest result; on generated-tree clusters the
    extra starts remove most of the cases where a single descent stalls in
    a local minimum (see ``bench/bench_boxes.py``). All starts run as one
    batch.

    Clusters flat to round-off (thinnest PCA extent <= ``PLANAR_RTOL`` times
    the largest) skip the jitter and get the exact minimum-area rectangle in
    the plane of their PCA box (its thinnest axis kept as the normal).

    The volume is never larger than the PCA box's: the PCA start is one of
    the starts and every accepted step lowers the volume; the final box
    (re-measured on all points after re-orthonormalising the axes) is
    replaced by the PCA box should round-off make it larger.

    ``return_info=True`` returns ``(box, info)`` with ``info`` a dict:
    ``iterations`` (summed over starts), ``final_step_deg`` (the step of the
    winning start's last, failed round; NaN for planar clusters),
    ``start_volume`` (the PCA box's), ``planar`` (bool), ``hull_vertices``.
    """
    _check_steps(step_deg, min_step_deg, max_iter, n_starts)
    p = _as_points(points)
    boxes, info = _jitter_clusters([p], step_deg, min_step_deg, max_iter, n_starts)
    if return_info:
        return boxes[0], {k: v[0] for k, v in info.items()}
    return boxes[0]


# ---- batched core -----------------------------------------------------------------
def _pca_frames_batched(p: np.ndarray, starts: np.ndarray, counts: np.ndarray):
    """Per-cluster mean (K, 3) and variance frames (K, 3, 3) of label-sorted (V, 3) ``p``
    (cluster k is ``p[starts[k]:starts[k] + counts[k]]``)."""
    mu = np.add.reduceat(p, starts, axis=0) / counts[:, None]
    d = p - np.repeat(mu, counts, axis=0)
    # scale each cluster to unit size first: eigenvectors do not change, and
    # tiny (or huge) clusters do not under- (over-) flow in the products
    size = np.maximum.reduceat(np.abs(d).max(axis=1), starts)
    size[~(size > 0)] = 1.0
    d = d / np.repeat(size, counts)[:, None]
    cov = np.empty((len(starts), 3, 3))
    for i in range(3):
        for j in range(i, 3):
            cov[:, i, j] = cov[:, j, i] = np.add.reduceat(d[:, i] * d[:, j], starts)
    return mu, _variance_frames(cov)


def _boxes_batched(p: np.ndarray, starts: np.ndarray, counts: np.ndarray, mu: np.ndarray,
                   frames: np.ndarray) -> tuple[list, np.ndarray, np.ndarray]:
    """Tight boxes of label-sorted ``p`` along ``frames`` (K, 3, 3), their (K,) volumes
    and (K,) half surface areas."""
    d = p - np.repeat(mu, counts, axis=0)
    q = np.zeros_like(d)
    for j in range(3):
        for c in range(3):
            q[:, j] += d[:, c] * np.repeat(frames[:, j, c], counts)
    lo = np.minimum.reduceat(q, starts, axis=0)
    hi = np.maximum.reduceat(q, starts, axis=0)
    centers = mu + np.einsum("kj,kjd->kd", 0.5 * (lo + hi), frames)
    half = 0.5 * (hi - lo)
    boxes = [OrientedBox.from_frame(centers[i], frames[i], half[i]) for i in range(len(frames))]
    ext = 2.0 * half
    vol, area = _measures(ext)
    return boxes, vol, area


def _jitter_grouped(hulls: list, frames: np.ndarray, step_deg, min_step_deg, max_iter):
    """Run :func:`_jitter` on hull vertex arrays (each (H_k, 3)) in start ``frames`` (J, 3, 3),
    in batches of similar hull size so the padding stays cheap. Returns rot (J, 3, 3),
    step (J,), iters (J,) and key (J, 2) = final (volume, half area) per start."""
    n = np.array([len(h) for h in hulls])
    rot = np.empty((len(hulls), 3, 3))
    step = np.empty(len(hulls))
    iters = np.empty(len(hulls), dtype=np.int64)
    key = np.empty((len(hulls), 2))
    order = np.argsort(n, kind="stable")
    for grp in np.array_split(order, max(1, int(np.ceil(len(order) / 64)))):
        if not grp.size:
            continue
        q = np.empty((len(grp), int(n[grp].max()), 3))
        for r, g in enumerate(grp):
            h = hulls[g] @ frames[g].T
            q[r, :len(h)] = h
            q[r, len(h):] = h[0]
        rot[grp], step[grp], iters[grp], key[grp, 0], key[grp, 1] = _jitter(q, step_deg, min_step_deg, max_iter)
    return rot, step, iters, key


def _unit_size(q: np.ndarray) -> np.ndarray:
    """(H, 3) centred points scaled to max |coordinate| 1 (rotations do not care, and the
    volumes compared by the jitter then neither under- nor overflow)."""
    size = np.abs(q).max()
    return q / size if size > 0 else q


def _jitter_clusters(clusters: list, step_deg: float, min_step_deg: float, max_iter: int, n_starts: int):
    """Jitter boxes for a list of (N_k, 3) float64 arrays; returns (boxes, info lists)."""
    counts = np.array([len(c) for c in clusters])
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    p = np.concatenate(clusters, axis=0)
    mu, frames = _pca_frames_batched(p, starts, counts)
    pca_boxes, pca_vol, pca_area = _boxes_batched(p, starts, counts, mu, frames)
    k = len(clusters)
    # start from the PCA box's (extent-sorted) frame
    start = np.stack([b.axes for b in pca_boxes])
    ext = np.stack([b.extents for b in pca_boxes])
    planar = ext[:, 2] <= PLANAR_RTOL * ext[:, 0]
    new = start.copy()
    step = np.full(k, np.nan)
    iters = np.zeros(k, dtype=np.int64)
    nhull = np.zeros(k, dtype=np.int64)
    for i in np.flatnonzero(planar):
        new[i] = _in_plane_min_rect(clusters[i], start[i])
    jit = np.flatnonzero(~planar)
    if jit.size:
        hulls = [_unit_size(_hull_vertices(clusters[i]) - mu[i]) for i in jit]
        nhull[jit] = [len(h) for h in hulls]
        # every (cluster, start) pair is one row of the batched jitter
        frame0 = np.einsum("sij,kjd->skid", _START_TURNS[:n_starts], start[jit]).reshape(-1, 3, 3)
        rot, st, it, key = _jitter_grouped(hulls * n_starts, frame0, step_deg, min_step_deg, max_iter)
        frames_out = (rot @ frame0).reshape(n_starts, len(jit), 3, 3)
        key = key.reshape(n_starts, len(jit), 2)
        best = np.lexsort((key[..., 1], key[..., 0]), axis=0)[0]       # (J,) winning start
        cols = np.arange(len(jit))
        new[jit] = frames_out[best, cols]
        step[jit] = st.reshape(n_starts, -1)[best, cols]
        iters[jit] = it.reshape(n_starts, -1).sum(axis=0)
    new = _orthonormalize(new)
    boxes, vol, area = _boxes_batched(p, starts, counts, mu, new)
    worse = (vol > pca_vol) | ((vol == pca_vol) & (area > pca_area))
    for i in np.flatnonzero(worse):
        boxes[i] = pca_boxes[i]
    info = {
        "iterations": iters.tolist(),
        "final_step_deg": step.tolist(),
        "start_volume": pca_vol.tolist(),
        "planar": planar.tolist(),
        "hull_vertices": nhull.tolist(),
    }
    return boxes, info


# ---- many clusters ----------------------------------------------------------------------
def fit_boxes(points, labels, method: str = "jitter", **jitter_options) -> list[OrientedBox]:
    """One box per cluster: ``boxes[k]`` bounds ``points[labels == k]``.

    points (V, 3) float, labels (V,) int in ``0..K-1`` with every value used.
    ``method`` is ``"jitter"`` (:func:`minimum_volume_box`, batched over all
    clusters; ``jitter_options`` are its ``step_deg``, ``min_step_deg``,
    ``max_iter``, ``n_starts``), ``"pca"`` (:func:`principal_axes_box`) or
    ``"regression"`` (:func:`regression_plane_box`).
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    p = _as_points(points)
    lab = np.asarray(labels)
    if lab.ndim != 1 or len(lab) != len(p):
        raise ValueError(f"labels must have shape ({len(p)},), got shape {lab.shape}")
    if lab.dtype.kind not in "iub":
        if lab.dtype.kind == "f" and np.all(np.isfinite(lab)) and np.all(lab == np.round(lab)):
            lab = lab.astype(np.int64)
        else:
            raise ValueError(f"labels must be integers, got dtype {lab.dtype}")
    lab = lab.astype(np.int64)
    if lab.min() < 0:
        raise ValueError(f"labels must be >= 0, got {int(lab.min())}")
    counts = np.bincount(lab)
    if np.any(counts == 0):
        raise ValueError(f"label {int(np.flatnonzero(counts == 0)[0])} has no points "
                         f"(labels must use every value 0..{len(counts) - 1})")
    order = np.argsort(lab, kind="stable")
    ps = p[order]
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    if method == "jitter":
        opts = {"step_deg": STEP_DEG, "min_step_deg": MIN_STEP_DEG, "max_iter": MAX_ITER, "n_starts": N_STARTS}
        unknown = set(jitter_options) - set(opts)
        if unknown:
            raise ValueError(f"unknown jitter options {sorted(unknown)}")
        opts.update(jitter_options)
        _check_steps(opts["step_deg"], opts["min_step_deg"], opts["max_iter"], opts["n_starts"])
        return _jitter_clusters(np.split(ps, starts[1:]), **opts)[0]
    if jitter_options:
        raise ValueError(f"options {sorted(jitter_options)} only apply to method='jitter'")
    mu, frames = _pca_frames_batched(ps, starts, counts)
    if method == "regression":
        for i, c in enumerate(np.split(ps, starts[1:])):
            frames[i] = _in_plane_min_rect(c, frames[i])
    return _boxes_batched(ps, starts, counts, mu, frames)[0]


def plane_rectangle(points, normal, offset: float):
    """Minimum-area rectangle of (N, 3) ``points`` projected on the plane normal . x = offset.

    Returns (center (3,), u (3,), v (3,), hu, hv): unit in-plane axes with
    u x v = normal and half sizes; the quad's corners are center +- hu u +- hv v.
    """
    p = _as_points(points)
    n = _as_vec(normal, "normal", (3,))
    n = n / np.linalg.norm(n)
    seed = np.array([0.0, 1.0, 0.0]) if abs(n[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(seed, n)
    u /= np.linalg.norm(u)
    frame = _in_plane_min_rect(p, np.stack([u, np.cross(n, u), n]))
    a, b = p @ frame[0], p @ frame[1]
    ca, cb = 0.5 * (a.max() + a.min()), 0.5 * (b.max() + b.min())
    center = n * offset + ca * frame[0] + cb * frame[1]
    return center, frame[0], frame[1], 0.5 * float(np.ptp(a)), 0.5 * float(np.ptp(b))
