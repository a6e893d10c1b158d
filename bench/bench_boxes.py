"""Oriented-box quality and speed on real vertex clusters, against trimesh.

    .venv/bin/python bench/bench_boxes.py [--repeat 2] [--scale 1.0]

Clusters: k-means (scipy ``kmeans2``, fixed seed) on the vertex positions of
the generated oak, spruce, birch and hazel and, when ../shared/models/ez-tree
is present, of the imported ez-tree OBJs. For every cluster it fits the PCA
box, the regression-plane box and the jittered box of :mod:`shared.cloud.boxes`,
and ``trimesh.bounds.oriented_bounds`` (volume = product of its extents).

Prints a markdown table: volume ratio to trimesh per method (mean, median,
95th percentile, fraction of clusters within 2 % / 5 % of trimesh or
smaller), and the time per method. All methods run in this one process on
the same clusters, interleaved per model; each model's time is the best of
``--repeat`` rounds, so timings in a table are comparable with each other
but not with another machine's.
"""
from __future__ import annotations

import argparse
import platform
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import trimesh
from scipy.cluster.vq import kmeans2

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from shared.cloud.boxes import fit_boxes, minimum_volume_box  # noqa: E402
from shared.plant.generator import generate  # noqa: E402

MODELS = Path(__file__).resolve().parents[2] / "shared" / "models" / "ez-tree"
GENERATED = {"oak": 512, "spruce": 512, "birch": 384, "hazel": 192}
IMPORTED = {"aspen_medium": 128, "bush_1": 192, "oak_large": 384, "pine_medium": 384}


def clusters_of(points: np.ndarray, k: int, seed: int = 0) -> np.ndarray:
    """(V,) labels 0..K'-1 from k-means on (V, 3) points (empty clusters dropped)."""
    with warnings.catch_warnings():  # "One of the clusters is empty": those labels are dropped below
        warnings.simplefilter("ignore", UserWarning)
        _, lab = kmeans2(points, k, seed=seed, minit="points")
    return np.unique(lab, return_inverse=True)[1]


def trimesh_volumes(points, labels, n):
    return np.array([np.prod(trimesh.bounds.oriented_bounds(points[labels == j])[1]) for j in range(n)])


def jitter_loop(points, labels, n, **kw):
    return [minimum_volume_box(points[labels == j], **kw) for j in range(n)]


METHODS = {
    # name: (function (points, labels, n) -> boxes or volumes, description)
    "trimesh oriented_bounds": lambda p, l, n: trimesh_volumes(p, l, n),
    "PCA box": lambda p, l, n: fit_boxes(p, l, "pca"),
    "regression-plane box": lambda p, l, n: fit_boxes(p, l, "regression"),
    "jitter, paper schedule (1 start, 1 deg steps)":
        lambda p, l, n: fit_boxes(p, l, "jitter", step_deg=1.0, min_step_deg=1.0, n_starts=1),
    "jitter, 1 start (32 -> 0.25 deg)": lambda p, l, n: fit_boxes(p, l, "jitter", n_starts=1),
    "jitter, default (4 starts, 32 -> 0.25 deg), fit_boxes": lambda p, l, n: fit_boxes(p, l, "jitter"),
    "jitter, default, minimum_volume_box per cluster": lambda p, l, n: jitter_loop(p, l, n),
}


def load_inputs(scale: float):
    out = []
    for name, k in GENERATED.items():
        out.append((name, "generator", generate(name, seed=0).positions.astype(np.float64), max(2, int(k * scale))))
    if MODELS.is_dir():
        from shared.plant.importer import load_model
        for name, k in IMPORTED.items():
            path = MODELS / f"{name}.obj"
            if path.exists():
                out.append((name, "ez-tree", load_model(path).positions.astype(np.float64), max(2, int(k * scale))))
    else:
        print(f"(ez-tree models not found at {MODELS}; generated plants only)\n")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=2, help="timing rounds per model (best is kept)")
    ap.add_argument("--scale", type=float, default=1.0, help="multiply the cluster counts")
    args = ap.parse_args()
    print(f"command: {' '.join([Path(sys.executable).name] + sys.argv)}")
    print(f"machine: {platform.machine()} {platform.processor() or ''}, python {platform.python_version()}, "
          f"numpy {np.__version__}, trimesh {trimesh.__version__}\n")

    inputs = load_inputs(args.scale)
    vols = {m: [] for m in METHODS}
    times = {m: 0.0 for m in METHODS}
    sizes = []  # largest PCA extent cubed, per cluster
    n_total, contained_ok = 0, True
    rows = []
    for name, source, pts, k in inputs:
        lab = clusters_of(pts, k)
        n = int(lab.max()) + 1
        counts = np.bincount(lab)
        rows.append(f"| {name} | {source} | {len(pts):,} | {n} | {int(np.median(counts))} | {counts.max()} |")
        n_total += n
        best = {m: np.inf for m in METHODS}
        result = {}
        for _ in range(max(1, args.repeat)):
            for m, fn in METHODS.items():        # interleaved: every method once per round
                t = time.perf_counter()
                result[m] = fn(pts, lab, n)
                best[m] = min(best[m], time.perf_counter() - t)
        sizes.append(np.array([b.extents[0] ** 3 for b in result["PCA box"]]))
        for m in METHODS:
            times[m] += best[m]
            r = result[m]
            if m.startswith("trimesh"):
                vols[m].append(np.asarray(r))
            else:
                vols[m].append(np.array([b.volume for b in r]))
                for j, b in enumerate(r):
                    contained_ok &= bool(b.contains(pts[lab == j], tol=1e-7).all())

    print("| model | source | vertices | clusters | median points | max points |")
    print("|---|---|---:|---:|---:|---:|")
    print("\n".join(rows))

    ref = np.concatenate(vols["trimesh oriented_bounds"])
    # ratios are meaningless for (numerically) flat clusters whose reference volume is ~0
    ok = ref > 1e-9 * np.concatenate(sizes)
    degenerate = int((~ok).sum())
    print(f"\n{n_total} clusters; {degenerate} with ~zero trimesh volume left out of the ratios; "
          f"all boxes contain their points: {contained_ok}\n")
    print("| method | clusters | mean volume / trimesh | median | p95 | within 2 % (or smaller) "
          "| within 5 % | total s | ms / cluster | time vs trimesh |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    t_ref = times["trimesh oriented_bounds"]
    for m in METHODS:
        r = np.concatenate(vols[m])[ok] / ref[ok]
        print(f"| {m} | {ok.sum()} | {r.mean():.4f} | {np.median(r):.4f} | {np.percentile(r, 95):.4f} "
              f"| {np.mean(r <= 1.02):.1%} | {np.mean(r <= 1.05):.1%} | {times[m]:.2f} "
              f"| {times[m] / n_total * 1e3:.2f} | {times[m] / t_ref:.2f}x |")
    print(f"\nSame run: every method timed in this process on the same {n_total} clusters, interleaved per "
          f"model, best of {max(1, args.repeat)} round(s) per model. trimesh's time is its per-cluster "
          f"oriented_bounds loop; 'fit_boxes' rows batch all clusters of a model; the "
          f"'per cluster' row calls minimum_volume_box once per cluster, like the trimesh loop.")


if __name__ == "__main__":
    main()
