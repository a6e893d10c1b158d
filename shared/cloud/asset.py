"""The billboard-cloud asset: quads, their atlas rectangles, and the baked atlases.

Holds no GL handles. Content-addressed: :func:`cloud_id` hashes the source
model and the build parameters, so a server can find a baked cloud before
(and instead of) baking it.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from shared.cloud.atlas_codec import decode_atlas, encode_atlas
from shared.wire import npzio

FORMAT_VERSION = 3
READABLE_VERSIONS = (1, 2, 3)  # 1 had no back atlas, 2 no visibility atlas; 3 may hold WebP atlases
OPTIONAL_ATLASES = ("back", "visibility")  # (1, 1, 4) when absent; older files lack them
LIGHTING_MODES = ("normal", "prelit", "color")


def cloud_id(model_hash: str, params: dict) -> str:
    """Content id of a cloud built from a model (by its hash) with ``params``."""
    blob = json.dumps({"model": model_hash, "params": params, "v": FORMAT_VERSION}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


@dataclass(eq=False)
class BillboardCloud:
    """N billboards with an atlas of size (H, W).

    corners  (N, 4, 3) float32  quad corners; uv (0,0), (1,0), (1,1), (0,1) of the billboard's rect
    normals  (N, 3)    float32  unit, (c1 - c0) x (c3 - c0) direction: the baked "front"
    clusters (N,)      int32    which cluster a billboard represents (crossed billboards share one)
    rects    (N, 4)    float32  atlas rectangle u0, v0, u1, v1 (uv, origin bottom-left)
    color    (H, W, 4) uint8    albedo (sRGB) + alpha: 0 outside; inside 128..254 = 0.5 + dither/2
    normal   (H, W, 4) uint8    object-space normal * 0.5 + 0.5, alpha 255 for leaf texels, 0 for bark
    prelit   (H, W, 4) uint8    lit colour with shadows for ``meta['prelit_sun']``, alpha as ``color``;
                                (1, 1, 4) when the asset has no pre-lit variant (horizon tiles)
    back     (H, W, 4) uint8    albedo seen from behind the quad (the side of each leaf that faces
                                that way), same uv and alpha as ``color``; (1, 1, 4) when the asset
                                has one colour for both sides. Format version 2.
    visibility (H, W, 4) uint8  what each texel's point sees past the plant's own leaves
                                (:mod:`shared.render.visibility`): r sky visibility, gb the sun's
                                visibility gradient * 0.5 + 0.5 in the cloud's frame, alpha as
                                ``color``; (1, 1, 4) when the asset has none (everything visible).
                                Format version 3.
    """

    corners: np.ndarray
    normals: np.ndarray
    clusters: np.ndarray
    rects: np.ndarray
    color: np.ndarray
    normal: np.ndarray
    prelit: np.ndarray
    back: np.ndarray | None = None
    visibility: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    _ATLASES = ("color", "normal", "prelit", "back", "visibility")
    _ARRAYS = ("corners", "normals", "clusters", "rects", *_ATLASES)

    def __post_init__(self):
        self.corners = np.ascontiguousarray(self.corners, np.float32)
        n = len(self.corners)
        if self.corners.shape != (n, 4, 3):
            raise ValueError(f"corners must be (N, 4, 3), got {self.corners.shape}")
        self.normals = np.ascontiguousarray(self.normals, np.float32).reshape(n, 3)
        self.clusters = np.ascontiguousarray(self.clusters, np.int32).reshape(n)
        self.rects = np.ascontiguousarray(self.rects, np.float32).reshape(n, 4)
        for name in OPTIONAL_ATLASES:
            if getattr(self, name) is None:
                setattr(self, name, np.zeros((1, 1, 4), np.uint8))
        for name in ("color", "normal", "prelit", *OPTIONAL_ATLASES):
            img = np.ascontiguousarray(getattr(self, name), np.uint8)
            if img.ndim != 3 or img.shape[2] != 4:
                raise ValueError(f"{name} atlas must be (H, W, 4) uint8, got {img.shape}")
            setattr(self, name, img)
        if self.color.shape != self.normal.shape:
            raise ValueError("color and normal atlases must have the same size")
        if self.prelit.shape != self.color.shape and self.prelit.shape[:2] != (1, 1):
            raise ValueError("the prelit atlas must match the colour atlas, or be 1x1 (no pre-lit variant)")
        if self.back.shape != self.color.shape and self.back.shape[:2] != (1, 1):
            raise ValueError("the back atlas must match the colour atlas, or be 1x1 (one colour for both sides)")
        if self.visibility.shape != self.color.shape and self.visibility.shape[:2] != (1, 1):
            raise ValueError(f"the visibility atlas must match the colour atlas {self.color.shape}, or be 1x1 "
                             f"(no visibility), got {self.visibility.shape}")
        if self.has_visibility:
            # The wire codec packs alpha as a mask: the colour's coverage, or all or nothing.
            va = self.visibility[..., 3]
            if not (np.array_equal(va, self.color[..., 3]) or np.isin(va, (0, 255)).all()):
                raise ValueError("the visibility atlas's alpha must be the colour atlas's alpha, or 0/255")
        if n and (self.rects.min() < 0 or self.rects.max() > 1):
            raise ValueError("atlas rects must lie within [0, 1]")

    @property
    def n_billboards(self) -> int:
        return len(self.corners)

    @property
    def atlas_size(self) -> tuple[int, int]:
        return self.color.shape[1], self.color.shape[0]

    @property
    def two_sided(self) -> bool:
        """True when the asset has a back colour atlas."""
        return self.back.shape == self.color.shape

    @property
    def has_visibility(self) -> bool:
        """True when the asset has a baked visibility atlas."""
        return self.visibility.shape == self.color.shape

    @property
    def id(self) -> str:
        return self.meta.get("id", "")

    def atlas_bytes(self) -> int:
        """GPU memory of the atlases with full mip chains (x 4/3)."""
        return int((self.color.nbytes + self.normal.nbytes + self.prelit.nbytes + self.back.nbytes
                    + self.visibility.nbytes) * 4 / 3)

    def quad_uvs(self) -> np.ndarray:
        """(N, 4, 2) atlas uv of each corner."""
        u0, v0, u1, v1 = self.rects.T
        return np.stack([np.stack([u0, v0], 1), np.stack([u1, v0], 1), np.stack([u1, v1], 1), np.stack([u0, v1], 1)], 1)

    # ---- persistence ------------------------------------------------------------
    def to_bytes(self, codecs: dict | None = None) -> bytes:
        """The asset as one .npz. Every atlas is exact unless ``codecs`` names it: atlas name
        -> keyword arguments of :func:`shared.cloud.atlas_codec.encode_atlas` (``quality``,
        ``planes``, ``lossless``), which stores it as WebP with its alpha as a coverage mask,
        and optionally ``alpha_of``: an atlas encoded before it (in :attr:`_ATLASES` order)
        whose alpha it shares, stored once when the two are equal."""
        arrays = {k: getattr(self, k) for k in self._ARRAYS}
        entries = {}
        unknown = set(codecs or ()) - set(self._ATLASES)
        if unknown:
            raise ValueError(f"codecs name {sorted(unknown)}, not atlases of {self._ATLASES}")
        for name in (n for n in self._ATLASES if n in (codecs or {})):
            kwargs = dict(codecs[name])
            alpha_of = kwargs.pop("alpha_of", None)
            img = arrays[name]
            if img.shape[:2] == (1, 1):  # an absent atlas: nothing to encode
                continue
            if alpha_of is not None and (alpha_of not in entries or "alpha_of" in entries[alpha_of]):
                raise ValueError(f"{name}'s alpha_of {alpha_of!r} must be an atlas encoded before it with its "
                                 f"own alpha (encoded so far: {sorted(entries)})")
            entries[name], parts = encode_atlas(img, **kwargs)
            del arrays[name]
            if alpha_of is not None and np.array_equal(img[..., 3], getattr(self, alpha_of)[..., 3]):
                entries[name]["alpha_of"] = alpha_of
                del parts["alpha"]
            arrays.update({f"{name}.{k}": v for k, v in parts.items()})
        header = {"format": "cloudforest.cloud", "version": FORMAT_VERSION, "meta": self.meta, "atlases": entries}
        return npzio.dumps({"header": np.frombuffer(json.dumps(header, sort_keys=True).encode(), np.uint8), **arrays})

    @classmethod
    def from_bytes(cls, data: bytes) -> "BillboardCloud":
        try:
            z = npzio.loads(data)
            header = json.loads(bytes(z["header"]).decode())
        except Exception as err:
            raise ValueError(f"not a cloudforest billboard-cloud file: {err}") from err
        if header.get("format") != "cloudforest.cloud" or header.get("version") not in READABLE_VERSIONS:
            raise ValueError(f"unsupported cloud file (format {header.get('format')!r}, version {header.get('version')})")
        codecs = header.get("atlases") or {}
        try:
            arrays = {}
            for k in cls._ARRAYS:
                if k in codecs:
                    src = codecs[k].get("alpha_of", k)
                    if src != k and (src not in codecs or "alpha_of" in codecs[src]
                                     or codecs[src].get("alpha") != codecs[k].get("alpha")):
                        raise ValueError(f"{k}'s alpha_of {src!r} names no atlas with its own {codecs[k].get('alpha')!r} alpha")
                    arrays[k] = decode_atlas(codecs[k], z[f"{k}.rgb"], z[f"{src}.alpha"])
                elif k not in OPTIONAL_ATLASES or k in z.files:
                    arrays[k] = z[k]
        except Exception as err:
            raise ValueError(f"corrupt cloudforest billboard-cloud file: {err}") from err
        return cls(**arrays, meta=header["meta"])

    def save(self, path: str | Path) -> Path:
        """Write one ``.npz`` file atomically (temp file + rename)."""
        return npzio.write_atomic(path, self.to_bytes())

    @classmethod
    def load(cls, path: str | Path) -> "BillboardCloud":
        return cls.from_bytes(Path(path).read_bytes())

    # ---- GLB export -------------------------------------------------------------
    def to_glb(self) -> bytes:
        """glTF 2.0 binary: one mesh, baseColorTexture + tangent-space normalTexture, alphaMode MASK."""
        import trimesh
        from PIL import Image

        n = self.n_billboards
        verts = self.corners.reshape(-1, 3)
        faces = (np.array([[0, 1, 2], [0, 2, 3]])[None] + 4 * np.arange(n)[:, None, None]).reshape(-1, 3)
        uv = self.quad_uvs().reshape(-1, 2)
        color = self.color.copy()
        color[..., 3] = np.where(color[..., 3] > 0, 255, 0)  # glTF MASK: no dither
        mat = trimesh.visual.material.PBRMaterial(
            name="billboards", baseColorTexture=Image.fromarray(color, "RGBA"),
            normalTexture=Image.fromarray(tangent_space_normals(self), "RGB"),
            alphaMode="MASK", alphaCutoff=0.5, doubleSided=True, metallicFactor=0.0, roughnessFactor=0.9)
        mesh = trimesh.Trimesh(vertices=verts, faces=faces, process=False,
                               visual=trimesh.visual.TextureVisuals(uv=uv, material=mat))
        return trimesh.Scene(mesh).export(file_type="glb")


def tangent_space_normals(cloud: BillboardCloud) -> np.ndarray:
    """(H, W, 3) uint8: the object-space normal atlas re-expressed in each billboard's
    (u, v, n) frame, which is what glTF's normalTexture means."""
    h, w = cloud.normal.shape[:2]
    obj = cloud.normal[..., :3].astype(np.float32) / 127.5 - 1.0
    out = np.zeros((h, w, 3), np.float32)
    out[..., 2] = 1.0
    for i in range(cloud.n_billboards):
        u0, v0, u1, v1 = cloud.rects[i]
        x0, x1 = int(round(u0 * w)), int(round(u1 * w))
        # image rows run top-down, uv v bottom-up
        y0, y1 = int(round((1 - v1) * h)), int(round((1 - v0) * h))
        c = cloud.corners[i]
        t = c[1] - c[0]
        b = c[3] - c[0]
        t /= max(np.linalg.norm(t), 1e-12)
        b /= max(np.linalg.norm(b), 1e-12)
        frame = np.stack([t, b, cloud.normals[i]])
        out[y0:y1, x0:x1] = obj[y0:y1, x0:x1] @ frame.T
    return np.clip((out * 0.5 + 0.5) * 255.0 + 0.5, 0, 255).astype(np.uint8)
