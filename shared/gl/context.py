"""One way to get a moderngl context, with or without a window or a GPU."""
from __future__ import annotations

import os

import moderngl

GL_VERSION = 330

_MISSING_HELP = (
    "No OpenGL context could be created. On Debian/Ubuntu install Mesa's EGL "
    "drivers: `sudo apt-get install -y libegl1 libegl-mesa0 libgl1-mesa-dri` "
    "(on an NVIDIA machine the driver's libEGL_nvidia is used instead). "
    "Underlying error: {err}"
)


_standalone: moderngl.Context | None = None


class GLContextError(RuntimeError):
    """No GL context could be made; the message names the packages to install."""


def create_context(window: bool | None = None, require: int = GL_VERSION) -> moderngl.Context:
    """Return a moderngl context.

    With ``window=True`` (or ``None`` and a current context exists, as inside a
    window toolkit's draw callback) the current window's context is wrapped.
    Otherwise a standalone EGL context is made: Mesa llvmpipe on a machine with
    no GPU, the vendor's EGL on a GPU machine.
    """
    if window or window is None:
        try:
            return moderngl.create_context(require=require)
        except Exception as err:  # no current context: fall through to EGL
            if window:
                raise GLContextError(_MISSING_HELP.format(err=err)) from err
    global _standalone
    if _standalone is not None and _standalone.version_code >= require:
        # One standalone context per process: a second one would become current
        # and leave every object of the first drawing into the wrong context.
        return _standalone
    backend = os.environ.get("CLOUDFOREST_GL_BACKEND", "egl")
    try:
        _standalone = moderngl.create_standalone_context(require=require, backend=backend)
    except Exception as err:
        raise GLContextError(_MISSING_HELP.format(err=err)) from err
    return _standalone


def describe(ctx: moderngl.Context) -> str:
    """A one-line description of the renderer, for logs and result tables."""
    info = ctx.info
    return f"{info['GL_RENDERER']} / OpenGL {info['GL_VERSION']}"


def is_software(ctx: moderngl.Context) -> bool:
    """True on a CPU rasteriser (llvmpipe, softpipe, swrast), where some features cost far more."""
    r = ctx.info["GL_RENDERER"].lower()
    return any(k in r for k in ("llvmpipe", "softpipe", "swrast", "lavapipe"))
