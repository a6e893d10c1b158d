"""Pictures and counts for docs/plants.md.

    .venv/bin/python bench/plant_gallery.py

Renders every preset and every ez-tree import (front and three-quarter views)
to docs/img/plants/ and prints the markdown table of counts.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from shared.plant.generator import generate
from shared.gl.context import create_context
from shared.render.reference import composite, render_views
from shared.plant.species import PRESETS

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "img" / "plants"
MODELS = ROOT.parent / "shared" / "models" / "ez-tree"


def main() -> None:
    OUT.mkdir(parents=True, exist_ok=True)
    ctx = create_context(window=False)
    models = [(name, "preset", generate(name, seed=0)) for name in PRESETS]
    if MODELS.is_dir():
        from shared.plant.importer import load_model
        models += [(p.stem, "ez-tree import", load_model(p)) for p in sorted(MODELS.glob("*.obj"))]
    print("| model | source | picture | triangles | bark | leaf | branches by level |")
    print("|---|---|---|---:|---:|---:|---|")
    for name, source, m in models:
        views = render_views(m, size=320, ctx=ctx, views=("front", "three_quarter"))
        sheet = np.hstack([composite(views["front"]), composite(views["three_quarter"])])
        Image.fromarray(sheet).save(OUT / f"{name}.png", optimize=True)
        c = m.counts()
        levels = ", ".join(str(n) for n in c["branches_by_level"])
        print(f"| {name} | {source} | ![{name}](img/plants/{name}.png) | {c['triangles']:,} | "
              f"{c['bark_triangles']:,} | {c['leaf_triangles']:,} | {levels} |")


if __name__ == "__main__":
    main()
