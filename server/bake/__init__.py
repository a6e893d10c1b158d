"""Baking: billboard-cloud textures and atlases, rendered with GL."""
