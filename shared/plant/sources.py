"""Turn a command-line plant argument (preset name or file) into a PlantModel."""
from __future__ import annotations

from pathlib import Path

from shared.plant.model import PlantModel
from shared.plant.species import PRESETS


def load_plant(spec: str, seed: int = 0, detail: float = 1.0, up: str = "y", scale: float = 1.0) -> PlantModel:
    """A preset species name is generated; a ``.npz`` file is loaded; OBJ/glTF/GLB is imported."""
    if spec in PRESETS:
        from shared.plant.generator import generate
        return generate(spec, seed=seed, detail=detail)
    path = Path(spec)
    if not path.exists():
        raise ValueError(f"{spec!r} is neither a species preset ({', '.join(PRESETS)}) nor an existing file")
    if path.suffix.lower() == ".npz":
        return PlantModel.load(path)
    from shared.plant.importer import load_model
    return load_model(path, up=up, scale=scale)
