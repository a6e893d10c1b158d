"""Import plant meshes (OBJ, glTF, GLB) through trimesh into a :class:`PlantModel`.

:func:`load_model` reads a file, bakes its scene graph, turns its materials
into bark or leaf :class:`Material` s and recovers the branch hierarchy.

Files made by tree generators usually carry no hierarchy (ez-tree OBJs are one
``branches`` and one ``leaves`` object), so :func:`recover_hierarchy` rebuilds
one from the geometry alone: each connected bark tube is a branch; its centre
line is traced; it hangs off the bigger branch its base sits in (or else the
nearest bigger one); each leaf joins the branch its stem sits on.

Modules: :mod:`.loading` (files and scene graphs), :mod:`.materials` (bark or
leaf materials and their textures), :mod:`.hierarchy` (branches and parents),
:mod:`.centre_lines` (each branch's traced centre line), :mod:`.errors`.
Names with a leading underscore are private to the package.

Shapes: V vertices, T triangles, B branches.
"""
from shared.plant.importer.errors import ModelImportError, TextureWarning
from shared.plant.importer.hierarchy import recover_hierarchy
from shared.plant.importer.loading import SUFFIXES, load_model

__all__ = ["load_model", "recover_hierarchy", "ModelImportError", "TextureWarning", "SUFFIXES"]
