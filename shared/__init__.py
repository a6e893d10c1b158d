"""The pipeline's stages, importable by the server and the client alike.

Stages, each a sub-package (imports go downwards only, checked by import-linter):

- :mod:`shared.render` cameras, lights, the crossfade rule and the draw passes
- :mod:`shared.world`  terrain, implicit placement, the tile pyramid, merged far tiles
- :mod:`shared.cloud`  clustering, minimum-volume boxes, billboards, the cloud asset
- :mod:`shared.plant`  plant models, species presets, the generator and the importer
- :mod:`shared.wire` and :mod:`shared.gl` at the bottom: wire formats and GL plumbing
"""
