"""``cloudforest-bake evaluate``: billboard clouds against geometry with the standard metric.

Per model, method and budget: the metric of :mod:`server.metric` (unlit
albedo, orthographic views, 4 x 4 supersampled soft IoU, RGB SSIM on grey,
RMSE, colour difference), the metric's floor (the geometry against itself a
quarter pixel off) and the crude baseline (k-means of the vertices into 64
clusters, three crossed quads each: 192 quads). Writes quality.csv,
quality.json, quality.md (tables), quality_plot.png and a picture of the worst
view of the worst model (geometry, cloud, difference) to ``--out``.
"""
from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from shared.cloud.params import BILLBOARD_BUDGET
from shared.gl.context import create_context, describe
from shared.plant.species import PRESETS

from .bake.cloud_baker import build_cloud
from .metric import AlbedoMetric

MODELS_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "models"
BASELINE = ("baseline", 192)   # method, quads: 64 clusters x 3 crossed quads
DEFAULT_METHOD = "hierarchy"
QUICK = {"models": "oak,fern,oak_large", "methods": DEFAULT_METHOD, "budgets": "16,64", "views": 8}
FIELDS = ("model", "method", "budget", "quads", "clusters", "build_s", "atlas", "atlas_fill", "plan",
          "iou", "ssim", "rmse", "color_diff", "worst_view", "worst_iou")


def model_files(models_dir: Path) -> dict[str, Path]:
    """Model files under ``models_dir`` (any depth) by stem."""
    if not models_dir.is_dir():
        return {}
    return {p.stem: p for p in sorted(models_dir.rglob("*")) if p.suffix.lower() in (".obj", ".glb", ".gltf")}


def _models(spec: str, models_dir: Path, file_scale: float):
    from shared.plant.sources import load_plant
    files = model_files(models_dir)
    names = list(PRESETS) + list(files) if spec == "all" else spec.split(",")
    for name in names:
        if name in PRESETS:
            yield name, load_plant(name)
        elif name in files:
            yield name, load_plant(str(files[name]), scale=file_scale)
        else:  # a path
            yield Path(name).stem, load_plant(name, scale=file_scale)


def run_report(args) -> int:
    """Build every model's clouds, score them, and write the report to ``args.out``."""
    if args.quick:
        for key, value in QUICK.items():
            if getattr(args, key) is None:
                setattr(args, key, value)
    for key, value in {"models": "all", "methods": "hierarchy,kmeans,isodata,decoret",
                       "budgets": "8,16,32,64,128,256", "views": 32}.items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    methods = args.methods.split(",")
    budgets = [int(b) for b in args.budgets.split(",")]
    if min(budgets) < 1:
        raise ValueError(f"--budgets {args.budgets!r} must be positive")
    models_dir = Path(args.models_dir) if args.models_dir else MODELS_DIR
    ctx = create_context(window=False)
    t_start = time.perf_counter()
    models = list(_models(args.models, models_dir, args.file_scale))
    jobs = [(m, b) for m in methods for b in budgets] + [BASELINE]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, floors, worst = [], {}, None
    with tqdm(total=len(models) * (len(jobs) + 1), desc="evaluate", unit="step") as bar:
        for name, model in models:
            bar.set_postfix_str(f"{name}: reference views")
            metric = AlbedoMetric(ctx, model, n_views=args.views, size=args.span)
            floors[name] = metric.floor
            bar.update(1)
            for method, budget in jobs:
                bar.set_postfix_str(f"{name}: {method} {budget}")
                t0 = time.perf_counter()
                extra = {"turn_leaves": False} if method == BASELINE[0] else {}
                cloud = build_cloud(model, ctx=ctx, method=method, n_billboards=budget, **extra)
                build_s = time.perf_counter() - t0
                q = metric.score(cloud)
                rows.append({"model": name, "method": method, "budget": budget, "quads": cloud.n_billboards,
                             "clusters": cloud.meta.get("n_clusters", 0), "build_s": round(build_s, 2),
                             "atlas": cloud.atlas_size[0], "atlas_fill": round(cloud.meta.get("atlas_fill", 0), 3),
                             "plan": cloud.meta.get("selected", "planner"),  # which candidate won (planner: no choice)
                             **{k: q[k] for k in FIELDS[FIELDS.index("iou"):]}})
                if method == DEFAULT_METHOD and budget == BILLBOARD_BUDGET and (worst is None or q["iou"] < worst[0]):
                    worst = (q["iou"], name, metric, cloud, q["worst_view"])
                bar.update(1)
    if worst is not None:
        _, name, metric, cloud, view = worst
        img = metric.render_cloud(cloud)[view]
        ref = metric.reference[view]
        Image.fromarray(np.hstack([metric.picture(ref), metric.picture(img), metric.difference(ref, img)])) \
            .save(out / f"worst_{name}.png", optimize=True)
    with open(out / "quality.csv", "w", newline="") as f:
        w = csv.DictWriter(f, FIELDS)
        w.writeheader()
        w.writerows(rows)
    meta = {"renderer": describe(ctx), "views": args.views, "span": args.span, "models": [n for n, _ in models],
            "seconds": round(time.perf_counter() - t_start, 1)}
    (out / "quality.json").write_text(json.dumps({**meta, "floors": floors, "rows": rows}, indent=1))
    (out / "quality.md").write_text(tables(rows, floors))
    plot(rows, floors, out / "quality_plot.png")
    print(tables(rows, floors))
    print(f"{len(rows)} clouds on {len(models)} models in {meta['seconds']:.0f} s; results in {out.resolve()}/")
    return 0


def _mean(rows, key):
    return float(np.mean([r[key] for r in rows]))


def tables(rows: list[dict], floors: dict) -> str:
    """Markdown: means over models per (method, budget) with the floor, then every model at the default budget."""
    floor_iou = np.mean([f["iou"] for f in floors.values()])
    floor_ssim = np.mean([f["ssim"] for f in floors.values()])
    lines = [f"Floor (geometry against itself a quarter pixel off), mean over {len(floors)} models: "
             f"IoU {floor_iou:.3f}, SSIM {floor_ssim:.3f}.", "",
             "| method | budget | quads (mean) | IoU | min IoU | SSIM | min SSIM | RMSE | colour diff | build s | atlas fill |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    keys = sorted({(r["method"], r["budget"]) for r in rows})
    for method, budget in keys:
        sub = [r for r in rows if r["method"] == method and r["budget"] == budget]
        lines.append(f"| {method} | {budget} | {_mean(sub, 'quads'):.1f} | {_mean(sub, 'iou'):.3f} | "
                     f"{min(r['iou'] for r in sub):.3f} | {_mean(sub, 'ssim'):.3f} | {min(r['ssim'] for r in sub):.3f} | "
                     f"{_mean(sub, 'rmse'):.3f} | {_mean(sub, 'color_diff'):.1f} | {_mean(sub, 'build_s'):.2f} | "
                     f"{_mean(sub, 'atlas_fill'):.2f} |")
    lines += ["", f"Per model: {DEFAULT_METHOD} at {BILLBOARD_BUDGET} against the {BASELINE[1]}-quad baseline and the floor.",
              "", "| model | plan | quads | IoU | SSIM | baseline IoU | baseline SSIM | floor IoU | floor SSIM |",
              "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for name, f in floors.items():
        ours = [r for r in rows if r["model"] == name and r["method"] == DEFAULT_METHOD and r["budget"] == BILLBOARD_BUDGET]
        base = [r for r in rows if r["model"] == name and r["method"] == BASELINE[0]]
        if ours and base:
            o, b = ours[0], base[0]
            lines.append(f"| {name} | {o.get('plan', 'planner')} | {o['quads']} | {o['iou']:.3f} | {o['ssim']:.3f} | {b['iou']:.3f} | {b['ssim']:.3f} | "
                         f"{f['iou']:.3f} | {f['ssim']:.3f} |")
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], floors: dict, path: Path) -> None:
    """IoU and SSIM against quad count per method (mean over models), baseline and floor, saved to ``path``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, key, label in zip(axes, ("iou", "ssim"), ("soft IoU (4x4 supersampled)", "SSIM (RGB on grey)")):
        for m in sorted({r["method"] for r in rows} - {BASELINE[0]}):
            sub = [r for r in rows if r["method"] == m]
            budgets = sorted({r["budget"] for r in sub})
            x = [np.mean([r["quads"] for r in sub if r["budget"] == b]) for b in budgets]
            y = [np.mean([r[key] for r in sub if r["budget"] == b]) for b in budgets]
            ax.plot(x, y, "o-", label=m)
        base = [r for r in rows if r["method"] == BASELINE[0]]
        if base:
            ax.plot([_mean(base, "quads")], [_mean(base, key)], "ks", label=f"baseline ({BASELINE[1]} quads)")
        ax.axhline(np.mean([f[key] for f in floors.values()]), color="grey", ls="--", label="floor (1/4 px shift)")
        ax.set_xscale("log", base=2)
        ax.set_xlabel("quads (mean over models)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Billboard clouds against geometry (unlit albedo), mean over models")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
