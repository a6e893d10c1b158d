"""Rendering: cameras, lights, the crossfade rule, draw passes and the reference renderer."""
