"""GLSL programs, shipped in the wheel as package data (see shared.gl.shaders)."""
