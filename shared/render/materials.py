"""Material values as the shaders take them, with the one set of defaults.

A cloud carries its plant's materials in ``meta['materials']`` (``leaf`` and
``bark``: specular, shininess, translucency); an older or partial asset falls
back to :data:`CLOUD_MATERIAL_DEFAULTS`, the values of the generator's presets.
"""
from __future__ import annotations

from shared.gl.upload import upload_texture

CLOUD_MATERIAL_DEFAULTS = {
    "leaf": {"specular": 0.08, "shininess": 24.0, "translucency": 0.5},
    "bark": {"specular": 0.15, "shininess": 12.0, "translucency": 0.0},
}


def cloud_material_uniforms(materials: dict | None) -> dict:
    """``leaf_material`` and ``bark_material`` (specular, shininess, translucency) for a cloud's shader."""
    out = {}
    for kind in ("leaf", "bark"):
        m = {**CLOUD_MATERIAL_DEFAULTS[kind], **((materials or {}).get(kind) or {})}
        # bark never transmits light, whatever an asset says
        out[f"{kind}_material"] = (float(m["specular"]), float(m["shininess"]),
                                   float(m["translucency"]) if kind == "leaf" else 0.0)
    return out


def plant_material_uniforms(material, alpha_cutoff: float = 0.5) -> dict:
    """Uniforms of one :class:`shared.plant.model.Material` for the geometry shader."""
    return {"alpha_cutoff": float(alpha_cutoff) if material.is_leaf else 0.0, "specular": material.specular,
            "shininess": material.shininess, "translucency": material.translucency,
            "two_sided": material.is_leaf}


def upload_material_texture(ctx, material, srgb: bool = True):
    """A material's texture on the GPU: bark tiles (repeat), leaves keep their alpha-test coverage
    in every mip. ``srgb=False``: sampled as stored (the bakes and the metric compare the stored
    albedo)."""
    return upload_texture(ctx, material.texture, repeat=not material.is_leaf,
                          alpha_cutoff=0.5 if material.is_leaf else None, srgb=srgb)
