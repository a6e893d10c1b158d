"""How close a billboard cloud looks to its geometry under the project's lighting.

The standard, unlit metric that the quality report and ``cloudforest-bake cloud``
print is :mod:`server.metric`; this lit comparison is for the lighting modes
(``bench/bench_lighting.py``).

Both are rendered with the same lighting from directions spread over the
sphere (more on the upper hemisphere, where viewers are), at a distance where
the plant spans about ``span`` pixels. Per view: silhouette IoU of the
coverage masks, RGB RMSE over the union of the masks, and SSIM.
"""
from __future__ import annotations

import numpy as np
from skimage.metrics import structural_similarity

from shared.cloud.asset import BillboardCloud
from shared.gl.target import OffscreenTarget
from shared.plant.model import PlantModel
from shared.render.camera import Camera
from shared.render.lighting import Light, sun_direction
from shared.render.passes.billboards import BillboardPass
from shared.render.passes.geometry import GeometryPass

BACKGROUND = np.array([0.5, 0.5, 0.5])


def view_directions(n: int = 32, upper_fraction: float = 0.75) -> np.ndarray:
    """(n, 3) unit directions *from the plant toward the eye*: Fibonacci spirals,
    ``upper_fraction`` of them above the horizon."""
    if n < 2:
        raise ValueError(f"n {n!r} must be >= 2")
    n_up = int(round(n * upper_fraction))

    def spiral(k, y0, y1):
        i = np.arange(k) + 0.5
        y = y0 + (y1 - y0) * i / k
        r = np.sqrt(1 - y * y)
        phi = i * np.pi * (3 - np.sqrt(5))
        return np.stack([r * np.cos(phi), y, r * np.sin(phi)], 1)

    return np.vstack([spiral(n_up, 0.02, 0.97), spiral(n - n_up, -0.6, -0.02)])


def eval_cameras(bounds, directions: np.ndarray, fov: float = 30.0, fill: float = 0.8) -> list[Camera]:
    """Cameras at the directions, the bounding sphere's radius times ``fill``
    filling half the view: a plant's silhouette then spans about the image."""
    lo, hi = np.asarray(bounds, float)
    c = 0.5 * (lo + hi)
    r = 0.5 * float(np.linalg.norm(hi - lo))
    dist = r * fill / np.tan(np.radians(fov) / 2)
    return [Camera(position=c + d * dist, target=c, fov=fov, near=max(dist - 2 * r, 0.05), far=dist + 2 * r,
                   up=(0, 0, -1) if abs(d[1]) > 0.99 else (0, 1, 0)) for d in directions]


def _composite(img: np.ndarray) -> np.ndarray:
    a = img[..., 3:4].astype(np.float64) / 255.0
    return img[..., :3] / 255.0 * a + BACKGROUND * (1 - a)


def compare(ref: np.ndarray, test: np.ndarray) -> dict:
    """Metrics between two (H, W, 4) uint8 renders with coverage in alpha."""
    ma, mb = ref[..., 3] > 127, test[..., 3] > 127
    union = ma | mb
    inter = ma & mb
    ca, cb = _composite(ref), _composite(test)
    rmse = float(np.sqrt(np.mean((ca[union] - cb[union]) ** 2))) if union.any() else 0.0
    # Shading alone: where both show the plant, silhouette differences left out.
    shading = float(np.sqrt(np.mean((ca[inter] - cb[inter]) ** 2))) if inter.any() else 0.0
    # SSIM on luminance, averaged over the union of the silhouettes: over the
    # whole frame the flat background dominates and hides the differences.
    lum = np.array([0.2126, 0.7152, 0.0722])
    _, smap = structural_similarity(ca @ lum, cb @ lum, data_range=1.0, full=True)
    ssim = float(smap[union].mean()) if union.any() else 1.0
    # The plant's overall brightness: how the light's direction reads at a glance.
    tone = float(abs((ca[ma] @ lum).mean() - (cb[mb] @ lum).mean())) if ma.any() and mb.any() else 1.0
    return {"iou": float(inter.sum() / max(union.sum(), 1)), "rmse": rmse, "ssim": ssim, "rmse_shading": shading,
            "tone_error": tone}


class Evaluator:
    """Renders references once per model and compares any number of clouds with them."""

    def __init__(self, ctx, model: PlantModel, n_views: int = 32, span: int = 256,
                 suns=((35.0, 50.0), (215.0, 30.0), (125.0, 70.0))):
        self.ctx = ctx
        self.size = int(span * 1.0)
        self.cameras = eval_cameras(model.bounds(), view_directions(n_views))
        self.lights = [Light(sun_dir=sun_direction(*s)) for s in suns]
        self.target = OffscreenTarget(ctx, (self.size, self.size), samples=4)
        geo = GeometryPass(ctx)
        try:
            gpu = geo.upload(model)
            self.reference = [[self._render(lambda cam, lt: geo.draw(gpu, cam, lt, 1.0), cam, lt)
                               for cam in self.cameras] for lt in self.lights]
        except BaseException:
            self.target.release()  # nobody gets an evaluator to release it with
            raise
        finally:
            geo.release_all()

    def _render(self, draw, cam, light) -> np.ndarray:
        self.target.use(clear=(0, 0, 0, 0))
        draw(cam, light)
        return self.target.read()

    def evaluate(self, cloud: BillboardCloud, modes=("normal", "color", "prelit"), comparison_views: int = 8) -> dict:
        """Mean metrics per lighting mode: {mode: {iou, rmse, ssim}}.

        The first mode uses every view; the others (comparisons of lighting
        modes) every ``len(views) // comparison_views``-th view, to save time.
        """
        bp = BillboardPass(self.ctx)
        try:
            gpu = bp.upload(cloud)
            out = {}
            stride = max(1, len(self.cameras) // max(1, comparison_views))
            for mi, mode in enumerate(modes):
                rows = []
                views = range(len(self.cameras)) if mi == 0 else range(0, len(self.cameras), stride)
                for li, lt in enumerate(self.lights):
                    for ci in views:
                        cam = self.cameras[ci]
                        img = self._render(lambda c, l: bp.draw(gpu, c, l, 1.0, mode=mode), cam, lt)
                        rows.append(dict(compare(self.reference[li][ci], img), sub=ci % stride == 0))
                keys = ("iou", "rmse", "ssim", "rmse_shading", "tone_error")
                out[mode] = {k: float(np.mean([r[k] for r in rows])) for k in keys}
                if mi == 0:  # the same mode on the comparison views, for like-for-like tables
                    sub = [r for r in rows if r["sub"]]
                    out[mode + "@sub"] = {k: float(np.mean([r[k] for r in sub])) for k in keys}
        finally:
            bp.release_all()
        return out

    def render_pair(self, cloud: BillboardCloud, view: int, light: int = 0, mode: str = "normal"):
        """(reference, cloud) renders of one view and light, each (H, W, 4) uint8, for previews."""
        bp = BillboardPass(self.ctx)
        try:
            gpu = bp.upload(cloud)
            img = self._render(lambda c, l: bp.draw(gpu, c, l, 1.0, mode=mode), self.cameras[view],
                               self.lights[light])
        finally:
            bp.release_all()
        return self.reference[light][view], img

    def release(self) -> None:
        """Free the render target (the references are kept, as numpy arrays)."""
        self.target.release()

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc) -> None:
        self.release()
