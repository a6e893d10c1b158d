"""The implicit forest: world specs, terrain, hash-based placement, tiles and far tiles."""
