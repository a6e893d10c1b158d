"""What the importer raises and warns."""


class ModelImportError(ValueError):
    """A file could not be imported as a plant; the message names the file."""


class TextureWarning(UserWarning):
    """A material's texture could not be loaded and a flat colour stands in."""
