"""Procedural plants in the spirit of Weber and Penn (1995).

Branches of one recursion level are grown together as arrays of shape
(N, S + 1, 3) so a 100k-triangle tree takes a fraction of a second. The
random stream is a ``numpy.random.Generator`` seeded from (species, seed),
consumed in a fixed order, so the same inputs give identical bytes.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from shared.plant.model import BARK, LEAF, Material, PlantModel
from shared.plant.species import Level, Species, get_species
from shared.plant import textures

UP = np.array([0.0, 1.0, 0.0])


# ---- small vector helpers, all (N, 3) ----------------------------------------
def _normalize(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def _rotate(v: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues rotation of rows of ``v`` about unit rows of ``axis`` by ``angle`` (N,) radians."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    dot = np.sum(axis * v, axis=1, keepdims=True)
    return v * c + np.cross(axis, v) * s + axis * dot * (1.0 - c)


def _perpendicular(t: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each row of ``t``."""
    ref = np.where(np.abs(t[:, 1:2]) < 0.9, UP, np.array([1.0, 0.0, 0.0]))
    return _normalize(np.cross(t, ref))


def shape_ratio(shape: str, t: np.ndarray) -> np.ndarray:
    """Weber-Penn envelope: relative length of level-1 branches at position t in [0, 1]."""
    t = np.clip(t, 0.0, 1.0)
    if shape == "conical":
        return 1.0 - 0.92 * t
    if shape == "spherical":
        return 0.2 + 0.8 * np.sin(np.pi * t)
    if shape == "hemispherical":
        return 0.2 + 0.8 * np.sin(0.5 * np.pi * t)
    if shape == "cylindrical":
        return np.ones_like(t)
    if shape == "tapered_cylindrical":
        return 0.5 + 0.5 * (1.0 - t)
    if shape == "flame":
        return np.where(t <= 0.7, t / 0.7, (1.0 - t) / 0.3)
    if shape == "tend_flame":
        return np.where(t <= 0.7, 0.5 + 0.5 * t / 0.7, 0.5 + 0.5 * (1.0 - t) / 0.3)
    raise ValueError(f"unknown shape {shape!r}")


@dataclass
class _Branches:
    """One level's branches as arrays (no mesh yet)."""

    points: np.ndarray    # (N, S+1, 3)
    tangents: np.ndarray  # (N, S+1, 3)
    frames: np.ndarray    # (N, S+1, 3) a normal per point, parallel-transported
    radius: np.ndarray    # (N, S+1)
    length: np.ndarray    # (N,)
    ids: np.ndarray       # (N,) global branch ids
    parent: np.ndarray    # (N,) global parent ids, -1 for stems

    def sample(self, idx: np.ndarray, t: np.ndarray):
        """Position, tangent, frame normal and radius at fraction ``t`` along branches ``idx``."""
        s = self.points.shape[1] - 1
        x = np.clip(t, 0.0, 1.0) * s
        k = np.minimum(x.astype(np.int64), s - 1)
        f = (x - k)[:, None]
        pos = self.points[idx, k] * (1 - f) + self.points[idx, k + 1] * f
        tan = _normalize(self.tangents[idx, k] * (1 - f) + self.tangents[idx, k + 1] * f)
        nrm = self.frames[idx, k] * (1 - f) + self.frames[idx, k + 1] * f
        nrm = _normalize(nrm - tan * np.sum(nrm * tan, axis=1, keepdims=True))
        rad = self.radius[idx, k] * (1 - f[:, 0]) + self.radius[idx, k + 1] * f[:, 0]
        return pos, tan, nrm, rad


def _grow(rng, p0, d0, length, r0, lv: Level, segments: int) -> tuple:
    """Grow N branches from bases ``p0`` along ``d0``: centre lines, tangents, frames, radii."""
    n = len(p0)
    seg_len = length / segments
    pts = np.empty((n, segments + 1, 3))
    dirs = np.empty((n, segments, 3))
    pts[:, 0] = p0
    d = _normalize(d0)
    step = np.radians(lv.curve) / segments
    wobble = np.radians(lv.curve_var) * rng.standard_normal((segments, n))
    for k in range(segments):
        dirs[:, k] = d
        pts[:, k + 1] = pts[:, k] + d * seg_len[:, None]
        horiz = np.cross(d, UP)
        hn = np.linalg.norm(horiz, axis=1, keepdims=True)
        # Near-vertical branches have no defined "toward up" axis: wobble about a fixed one.
        axis = np.where(hn > 1e-3, horiz / np.maximum(hn, 1e-12), np.array([1.0, 0.0, 0.0]))
        angle = step + wobble[k] - lv.gravity * seg_len * hn[:, 0]
        d = _normalize(_rotate(d, axis, angle))
    tan = np.empty_like(pts)
    tan[:, 0] = dirs[:, 0]
    tan[:, -1] = dirs[:, -1]
    tan[:, 1:-1] = _normalize(dirs[:, 1:] + dirs[:, :-1])
    frames = np.empty_like(pts)
    frames[:, 0] = _perpendicular(tan[:, 0])
    for k in range(1, segments + 1):
        f = frames[:, k - 1]
        t = tan[:, k]
        frames[:, k] = _normalize(f - t * np.sum(f * t, axis=1, keepdims=True))
    u = np.linspace(0.0, 1.0, segments + 1)
    radius = r0[:, None] * (1.0 - lv.taper * u)[None, :]
    return pts, tan, frames, radius


def _tube_mesh(br: _Branches, ring: int, v_scale: float):
    """Tube vertices, normals, uvs and triangles for all branches of a level."""
    n, sp1, _ = br.points.shape
    theta = np.linspace(0.0, 2.0 * np.pi, ring + 1)
    c, s = np.cos(theta), np.sin(theta)
    binormal = np.cross(br.tangents, br.frames)
    # (N, S+1, R+1, 3)
    radial = br.frames[:, :, None, :] * c[None, None, :, None] + binormal[:, :, None, :] * s[None, None, :, None]
    pos = br.points[:, :, None, :] + radial * br.radius[:, :, None, None]
    seg = np.linalg.norm(np.diff(br.points, axis=1), axis=2)
    along = np.concatenate([np.zeros((n, 1)), np.cumsum(seg, axis=1)], axis=1)
    circumference = 2.0 * np.pi * np.maximum(br.radius[:, :1], 1e-4)
    v = along / circumference * v_scale
    uv = np.empty((n, sp1, ring + 1, 2))
    uv[..., 0] = (theta / (2.0 * np.pi))[None, None, :]
    uv[..., 1] = v[:, :, None]
    k, j = np.meshgrid(np.arange(sp1 - 1), np.arange(ring), indexing="ij")
    a = k * (ring + 1) + j
    b = a + 1
    c_ = a + ring + 1
    d = c_ + 1
    quad = np.stack([np.stack([a, b, d], -1), np.stack([a, d, c_], -1)], 2).reshape(-1, 3)
    per = sp1 * (ring + 1)
    tris = quad[None, :, :] + (np.arange(n) * per)[:, None, None]
    tri_branch = np.repeat(br.ids, len(quad))
    return (pos.reshape(-1, 3), radial.reshape(-1, 3), uv.reshape(-1, 2), tris.reshape(-1, 3), tri_branch)


def _quads(corners: np.ndarray, normals: np.ndarray):
    """Quads (N, 4, 3) corners in winding order -> vertex arrays and two triangles each."""
    n = len(corners)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.float64)
    uvs = np.broadcast_to(uv, (n, 4, 2)).reshape(-1, 2)
    tris = (np.array([[0, 1, 2], [0, 2, 3]])[None] + 4 * np.arange(n)[:, None, None]).reshape(-1, 3)
    return corners.reshape(-1, 3), np.repeat(normals, 4, axis=0), uvs, tris


class _Builder:
    def __init__(self):
        self.parts = []  # (positions, normals, uvs, triangles, material, branch)
        self.offset = 0

    def add(self, pos, nrm, uv, tris, material: int, branch):
        self.parts.append((pos, nrm, uv, tris + self.offset, np.full(len(tris), material, np.uint8), branch))
        self.offset += len(pos)

    def arrays(self):
        cols = list(zip(*self.parts))
        return [np.concatenate(c) for c in cols]


def _seed_stream(species: Species, seed: int) -> np.random.Generator:
    digest = hashlib.sha256(f"{species.name}:{seed}".encode()).digest()
    return np.random.default_rng(np.frombuffer(digest[:16], dtype=np.uint32))


def generate(species: Species | str, seed: int = 0, detail: float = 1.0) -> PlantModel:
    """Generate one plant.

    species : a :class:`Species` or a preset name (``shared.plant.species.PRESETS``)
    seed    : any int; same (species, seed, detail) gives identical bytes
    detail  : mesh resolution and leaf count multiplier, 0.05 to 4
    """
    if isinstance(species, str):
        species = get_species(species)
    if not (np.isfinite(detail) and 0.05 <= detail <= 4.0):
        raise ValueError(f"detail {detail!r} must be within [0.05, 4]")
    if not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed {seed!r} must be an int")
    rng = _seed_stream(species, int(seed))
    sq = detail ** 0.5

    def res(lv: Level):
        return max(2, round(lv.segments * sq)), max(3, round(lv.ring * sq))

    levels: list[_Branches] = []
    next_id = 0
    # ---- level 0: stems ------------------------------------------------------
    lv0 = species.levels[0]
    ns = species.stems
    height = species.height * (1.0 + species.height_var * rng.uniform(-1, 1))
    length = height * (1.0 + 0.15 * rng.uniform(-1, 1, ns)) if ns > 1 else np.array([height])
    if ns > 1:
        az = np.radians(137.5 * np.arange(ns) + rng.uniform(0, 360))
        tilt = np.radians(species.stem_spread * rng.uniform(0.4, 1.0, ns))
        d0 = np.stack([np.sin(tilt) * np.cos(az), np.cos(tilt), np.sin(tilt) * np.sin(az)], 1)
        p0 = np.stack([np.cos(az), np.zeros(ns), np.sin(az)], 1) * (0.03 * height) * rng.uniform(0.2, 1.0, (ns, 1))
    else:
        d0 = _normalize(np.array([[rng.normal(0, 0.03), 1.0, rng.normal(0, 0.03)]]))
        p0 = np.zeros((1, 3))
    r0 = np.full(ns, species.trunk_ratio * height)
    seg, _ = res(lv0)
    pts, tan, fr, rad = _grow(rng, p0, d0, length, r0, lv0, seg)
    levels.append(_Branches(pts, tan, fr, rad, length, np.arange(ns), np.full(ns, -1)))
    next_id = ns

    # ---- levels 1..: children of the previous level -------------------------------
    for depth in range(1, len(species.levels)):
        lv = species.levels[depth]
        par = levels[-1]
        rel = par.length / par.length.max()
        expected = lv.children * (rel if depth == 1 and ns == 1 else (0.2 + 0.8 * rel))
        counts = np.floor(expected + rng.uniform(0, 1, len(expected))).astype(np.int64)
        total = int(counts.sum())
        if total == 0:
            break
        pidx = np.repeat(np.arange(len(counts)), counts)
        order = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)  # index within parent
        cnt = counts[pidx]
        if lv.whorl > 1:
            whorls = np.maximum(1, -(-cnt // lv.whorl))
            wi = order // lv.whorl
            frac = (wi + 0.5 + 0.25 * rng.uniform(-1, 1, total)) / whorls
            az = 360.0 * (order % lv.whorl) / lv.whorl + wi * lv.rotate
        else:
            frac = (order + 0.5 + 0.4 * rng.uniform(-1, 1, total)) / cnt
            az = order * lv.rotate
        az = np.radians(az + lv.rotate_var * rng.standard_normal(total) + rng.uniform(0, 360, len(counts))[pidx])
        t = lv.start + (1.0 - lv.start) * np.clip(frac, 0.0, 1.0)
        pos, ptan, pnrm, prad = par.sample(pidx, t)
        pbin = np.cross(ptan, pnrm)
        radial = pnrm * np.cos(az)[:, None] + pbin * np.sin(az)[:, None]
        down = np.radians(lv.down + lv.down_var * rng.standard_normal(total))
        d0 = ptan * np.cos(down)[:, None] + radial * np.sin(down)[:, None]
        var = 1.0 + lv.length_var * rng.uniform(-1, 1, total)
        plen = par.length[pidx]
        if depth == 1:
            tt = (t - lv.start) / max(1e-6, 1.0 - lv.start)
            length = plen * lv.length_ratio * shape_ratio(species.shape, tt) * var
        else:
            length = plen * lv.length_ratio * (1.0 - 0.6 * t) * var
        length = np.maximum(length, 0.02)
        r0 = np.minimum(par.radius[pidx, 0] * (length / plen) ** lv.radius_power, 0.85 * prad)
        seg, _ = res(lv)
        pts, tan, fr, rad = _grow(rng, pos, d0, length, r0, lv, seg)
        ids = next_id + np.arange(total)
        next_id += total
        levels.append(_Branches(pts, tan, fr, rad, length, ids, par.ids[pidx]))

    # ---- meshes ----------------------------------------------------------------
    build = _Builder()
    for depth, br in enumerate(levels):
        _, ring = res(species.levels[depth])
        pos, nrm, uv, tris, tb = _tube_mesh(br, ring, v_scale=1.0)
        build.add(pos, nrm, uv, tris, 0, tb)
    _add_leaves(build, rng, species, levels, detail)

    positions, normals, uvs, triangles, material, branch = build.arrays()
    parent = np.concatenate([b.parent for b in levels])
    base = np.concatenate([b.points[:, 0] for b in levels])
    axis = np.concatenate([_normalize(b.points[:, -1] - b.points[:, 0]) for b in levels])
    tex_seed = int(rng.integers(0, 2**31))
    materials = (
        Material("bark", BARK, textures.bark_texture(species.bark, seed=tex_seed), specular=0.15, shininess=12.0),
        # shared.plant.textures puts v = 0 in row 0; model textures are images (row 0 on top,
        # uv origin bottom-left, as trimesh loads OBJ), hence the flip.
        Material("leaves", LEAF, textures.leaf_texture(species.leaves.shape, seed=tex_seed, **(
            {"color": species.leaves.color} if species.leaves.color else {}))[::-1].copy(), specular=0.08,
            shininess=24.0, translucency=0.55),
    )
    return PlantModel.from_unordered(
        branch=branch, parent=parent, base=base, axis=axis,
        positions=positions, normals=normals, uvs=uvs, triangles=triangles, material=material,
        materials=materials, name=species.name,
        meta={"species": species.name, "kind": species.kind, "seed": int(seed), "detail": float(detail),
              "generator": "cloudforest.weber-penn/1"},
    )


def _add_leaves(build: _Builder, rng, species: Species, levels: list[_Branches], detail: float) -> None:
    lf = species.leaves
    leafy = levels[-lf.levels:] if lf.levels <= len(levels) else levels
    size_scale = detail ** -0.5 if lf.mode != "strip" else 1.0
    for br in leafy:
        n = len(br.length)
        rel = br.length / br.length.max()
        per = lf.per_branch * (detail if lf.mode != "strip" else 1.0) * (0.3 + 0.7 * rel)
        counts = np.floor(per + rng.uniform(0, 1, n)).astype(np.int64)
        if lf.mode == "strip":
            _strip_leaves(build, rng, lf, br, counts)
            continue
        total = int(counts.sum())
        if total == 0:
            continue
        idx = np.repeat(np.arange(n), counts)
        order = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
        t = lf.start + (1.0 - lf.start) * (order + rng.uniform(0.1, 0.9, total)) / counts[idx]
        pos, tan, nrm, rad = br.sample(idx, t)
        size = (lf.size * size_scale * (1.0 + lf.size_var * rng.uniform(-1, 1, total)))[:, None]
        if lf.mode == "radial":
            az = rng.uniform(0, 2 * np.pi, total)
            radial = nrm * np.cos(az)[:, None] + np.cross(tan, nrm) * np.sin(az)[:, None]
            out = np.radians(rng.uniform(35, 70, total))[:, None]
            l = _normalize(tan * np.cos(out) + radial * np.sin(out) - UP * lf.droop * rng.uniform(0, 1, (total, 1)))
            width = 1.0
        else:  # along: sprays lying on the twig
            l = _normalize(tan + 0.1 * rng.standard_normal((total, 3)) - UP * lf.droop)
            width = 0.75
            pos = pos - l * size * 0.1
        w = np.cross(l, UP)
        bad = np.linalg.norm(w, axis=1) < 1e-3
        w[bad] = np.cross(l[bad], [1.0, 0.0, 0.0])
        w = _normalize(w)
        twist = np.radians(rng.uniform(-35, 35, total))
        n_ = np.cross(w, l)
        w = _normalize(w * np.cos(twist)[:, None] + n_ * np.sin(twist)[:, None])
        quads = [w]
        if lf.crossed:
            quads.append(_normalize(np.cross(w, l)))
        for wq in quads:
            half = wq * size * 0.5 * width
            corners = np.stack([pos - half, pos + half, pos + half + l * size, pos - half + l * size], 1)
            normal = _normalize(np.cross(wq, l))
            p, nn, uv, tris = _quads(corners, normal)
            build.add(p, nn, uv, tris, 1, np.repeat(br.ids[idx], 2))


def _strip_leaves(build: _Builder, rng, lf, br: _Branches, counts: np.ndarray) -> None:
    """One leaf strip following each branch's centre line (fern fronds, grass blades)."""
    keep = np.flatnonzero(counts > 0)
    if len(keep) == 0:
        return
    sp1 = br.points.shape[1]
    t = lf.start + (1.0 - lf.start) * np.linspace(0.0, 1.0, sp1)
    m = len(keep)
    idx = np.repeat(keep, sp1)
    pos, tan, nrm, rad = br.sample(idx, np.tile(t, m))
    w = np.cross(tan, UP)
    bad = np.linalg.norm(w, axis=1) < 1e-3
    w[bad] = nrm[bad]
    w = _normalize(w)
    size = lf.size * (1.0 + lf.size_var * rng.uniform(-1, 1, m))
    half = (w * np.repeat(size, sp1)[:, None] * 0.5).reshape(m, sp1, 3)
    pos = pos.reshape(m, sp1, 3)
    left, right = pos - half, pos + half
    verts = np.stack([left, right], 2).reshape(-1, 3)
    normal = _normalize(np.cross(w, tan)).reshape(m, sp1, 1, 3)
    normals = np.broadcast_to(normal, (m, sp1, 2, 3)).reshape(-1, 3)
    uv = np.stack(np.broadcast_arrays(np.array([0.0, 1.0])[None, None, :],
                                      np.linspace(0, 1, sp1)[None, :, None] + np.zeros((m, 1, 2))), -1)
    k = np.arange(sp1 - 1)
    a, b = 2 * k, 2 * k + 1
    one = np.concatenate([np.stack([a, b, b + 2], 1), np.stack([a, b + 2, a + 2], 1)])
    tris = (one[None] + (2 * sp1 * np.arange(m))[:, None, None]).reshape(-1, 3)
    build.add(verts, normals, uv.reshape(-1, 2), tris, 1, np.repeat(br.ids[keep], len(one)))
