"""Plants: the model, species presets, the procedural generator, the importer, textures."""
