"""``cloudforest-bake evaluate``: billboard clouds against geometry, per model, method and budget.

Writes quality.csv, quality.md (tables), quality_plot.png, and comparison
pictures in the spirit of the paper's Fig. 1 and Fig. 3 to ``--out``.
"""
from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np
from PIL import Image
from tqdm import tqdm

from shared.gl.context import create_context, describe
from shared.plant.species import PRESETS
from shared.render.reference import composite

from .bake.cloud_baker import build_cloud
from .evaluate import Evaluator

EZ_TREE = Path(__file__).resolve().parents[2] / "shared" / "models" / "ez-tree"
FIELDS = ("model", "method", "budget", "billboards", "clusters", "build_s", "atlas_mb",
          "iou", "rmse", "ssim", "rmse_normal_sub", "rmse_color", "ssim_color", "rmse_prelit", "ssim_prelit")


def _models(spec: str, ez_scale: float):
    from shared.plant.sources import load_plant
    names = list(PRESETS) + ([str(p) for p in sorted(EZ_TREE.glob("*.obj"))] if EZ_TREE.is_dir() else []) \
        if spec == "all" else spec.split(",")
    for name in names:
        is_file = name not in PRESETS
        model = load_plant(name, scale=ez_scale if is_file else 1.0)
        yield (Path(name).stem if is_file else name), model


def run_report(args) -> int:
    """Build every model's cloud per method and budget, compare each with its geometry, and write
    ``quality.csv``, ``quality.json``, a Markdown table and pictures to ``args.out``."""
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    methods = args.methods.split(",")
    budgets = [int(b) for b in args.budgets.split(",")]
    ctx = create_context(window=False)
    rows = []
    models = list(_models(args.models, args.ez_scale))
    jobs = [(n, m, meth, b) for n, m in models for meth in methods for b in (budgets if meth != "crossed2" else [2])]
    bar = tqdm(total=len(jobs), desc="clouds", unit="cloud")
    for name, model in models:
        with Evaluator(ctx, model, n_views=args.views, span=args.span) as ev:
            keep = {}
            for method in methods:
                for budget in budgets if method != "crossed2" else [2]:
                    t0 = time.perf_counter()
                    cloud = build_cloud(model, ctx=ctx, method=method, n_billboards=budget)
                    build_s = time.perf_counter() - t0
                    q = ev.evaluate(cloud)
                    rows.append({
                        "model": name, "method": method, "budget": budget, "billboards": cloud.n_billboards,
                        "clusters": cloud.meta.get("n_clusters", 0), "build_s": round(build_s, 2),
                        "atlas_mb": round(cloud.atlas_bytes() / 2**20, 1),
                        "iou": q["normal"]["iou"], "rmse": q["normal"]["rmse"], "ssim": q["normal"]["ssim"],
                        "rmse_normal_sub": q["normal@sub"]["rmse"], "rmse_color": q["color"]["rmse"],
                        "ssim_color": q["color"]["ssim"],
                        "rmse_prelit": q["prelit"]["rmse"], "ssim_prelit": q["prelit"]["ssim"],
                    })
                    if budget in (2, 32):
                        keep[method] = cloud
                    bar.update(1)
            _pictures(ev, keep, out, name)
    bar.close()
    with open(out / "quality.csv", "w", newline="") as f:
        w = csv.DictWriter(f, FIELDS)
        w.writeheader()
        w.writerows(rows)
    (out / "quality.json").write_text(json.dumps({"renderer": describe(ctx), "views": args.views,
                                                  "span": args.span, "rows": rows}, indent=1))
    (out / "quality.md").write_text(tables(rows))
    plot(rows, out / "quality_plot.png")
    print(f"{len(rows)} clouds evaluated; results in {out.resolve()}/")
    return 0


def _pictures(ev: Evaluator, clouds: dict, out: Path, name: str) -> None:
    """Fig. 1 (geometry, crossed planes, k-means, hierarchy) and Fig. 3
    (geometry, colour-only billboards, normal-textured billboards; side and top)."""
    side = 0
    top = int(np.argmax([c.position[1] for c in ev.cameras]))
    ref = composite(ev.reference[0][side])
    fig1 = [ref] + [composite(ev.render_pair(clouds[m], side)[1]) for m in ("crossed2", "kmeans", "hierarchy")
                    if m in clouds]
    Image.fromarray(np.hstack(fig1)).save(out / f"fig1_{name}.png", optimize=True)
    if "hierarchy" in clouds:
        rows = []
        for view in (side, top):
            for light in (0, 1):
                r, nrm = ev.render_pair(clouds["hierarchy"], view, light, mode="normal")
                _, col = ev.render_pair(clouds["hierarchy"], view, light, mode="color")
                rows.append(np.hstack([composite(r), composite(col), composite(nrm)]))
        Image.fromarray(np.vstack(rows)).save(out / f"fig3_{name}.png", optimize=True)


def tables(rows: list[dict]) -> str:
    """The report's Markdown table, one row per (model, method, budget)."""
    lines = ["| model | method | budget | billboards | IoU | RMSE | SSIM | RMSE normal tex. (8 views) | "
             "RMSE colour-only (8 views) | RMSE pre-lit (8 views) | build s | atlas MB |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['model']} | {r['method']} | {r['budget']} | {r['billboards']} | {r['iou']:.3f} | "
                     f"{r['rmse']:.3f} | {r['ssim']:.3f} | {r['rmse_normal_sub']:.3f} | {r['rmse_color']:.3f} | "
                     f"{r['rmse_prelit']:.3f} | {r['build_s']:.1f} | {r['atlas_mb']:.1f} |")
    return "\n".join(lines) + "\n"


def plot(rows: list[dict], path: Path) -> None:
    """IoU, SSIM and RMSE against billboard count per method (mean over models), saved to ``path``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    methods = sorted({r["method"] for r in rows})
    for ax, key, label in zip(axes, ("iou", "ssim", "rmse"), ("silhouette IoU", "SSIM", "RGB RMSE")):
        for m in methods:
            sub = [r for r in rows if r["method"] == m]
            budgets = sorted({r["budget"] for r in sub})
            x = [np.mean([r["billboards"] for r in sub if r["budget"] == b]) for b in budgets]
            y = [np.mean([r[key] for r in sub if r["budget"] == b]) for b in budgets]
            ax.plot(x, y, "o-" if len(x) > 1 else "s", label=m)
        ax.set_xscale("log", base=2)
        ax.set_xlabel("billboards (mean over models)")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle("Billboard clouds against geometry, mean over models (normal-textured lighting)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
