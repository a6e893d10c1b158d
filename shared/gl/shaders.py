"""Load GLSL programs from the ``shaders/`` folder, with #defines and #include.

Every program in the project comes through :func:`load_program`, so a shader
edit is picked up in one place and compiled programs are shared per context.
"""
from __future__ import annotations

import functools
import importlib.resources
import re
from pathlib import Path
from typing import Mapping

import moderngl

GLSL_VERSION = "#version 330 core"
_INCLUDE = re.compile(r'^\s*#include\s+"([^"]+)"\s*$', re.MULTILINE)


class ShaderError(RuntimeError):
    """A shader file is missing or fails to compile; names the file."""


@functools.cache
def shader_dir() -> Path:
    """The folder that holds the GLSL files, from a checkout or an installed wheel."""
    checkout = Path(__file__).resolve().parents[2] / "shaders"
    if (checkout / "lighting.glsl").is_file():
        return checkout
    try:
        installed = Path(str(importlib.resources.files("cloudforest_shaders")))
    except (ModuleNotFoundError, NotADirectoryError, TypeError):
        installed = None
    if installed is not None and (installed / "lighting.glsl").is_file():
        return installed
    raise ShaderError(f"shader folder not found (looked in {checkout} and the installed package)")


@functools.cache
def _read(name: str) -> str:
    path = shader_dir() / name
    if not path.is_file():
        raise ShaderError(f"shader file {name!r} not found in {shader_dir()}")
    text = path.read_text()

    def include(m: re.Match) -> str:
        return _read(m.group(1))

    return _INCLUDE.sub(include, text)


def source(name: str, defines: Mapping[str, object] | None = None) -> str:
    """The full source of one shader stage: version line, defines, includes resolved."""
    lines = [GLSL_VERSION]
    for key, value in sorted((defines or {}).items()):
        if not re.fullmatch(r"[A-Z_][A-Z0-9_]*", key):
            raise ValueError(f"define name {key!r} must be upper-case identifier")
        lines.append(f"#define {key} {'' if value is True else value}")
    lines.append("#line 1")
    return "\n".join(lines) + "\n" + _read(name)


_programs: dict[tuple, moderngl.Program] = {}


def load_program(
    ctx: moderngl.Context,
    vertex: str,
    fragment: str,
    defines: Mapping[str, object] | None = None,
    geometry: str | None = None,
) -> moderngl.Program:
    """A compiled program, cached per (context, files, defines)."""
    key = (id(ctx), vertex, fragment, geometry, tuple(sorted((defines or {}).items())))
    prog = _programs.get(key)
    if prog is not None and prog.ctx is ctx:
        return prog
    try:
        prog = ctx.program(
            vertex_shader=source(vertex, defines),
            fragment_shader=source(fragment, defines),
            geometry_shader=source(geometry, defines) if geometry else None,
        )
    except moderngl.Error as err:
        raise ShaderError(f"compiling {vertex}/{fragment} with {dict(defines or {})}: {err}") from err
    _programs[key] = prog
    return prog


def release_programs(ctx: moderngl.Context) -> None:
    """Drop the cached programs of a context that is about to be released."""
    for key in [k for k, p in _programs.items() if k[0] == id(ctx)]:
        _programs.pop(key).release()
