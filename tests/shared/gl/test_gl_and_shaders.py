import moderngl
import pytest

from shared.gl import shaders
from shared.gl.context import GLContextError, create_context, describe


def test_context_is_headless_core(gl_ctx):
    assert gl_ctx.version_code >= 330
    assert describe(gl_ctx)


def test_missing_backend_error_names_packages(monkeypatch):
    def boom(**kw):
        raise Exception("eglGetDisplay failed")
    monkeypatch.setattr(moderngl, "create_standalone_context", boom)
    monkeypatch.setattr("shared.gl.context._standalone", None)  # no cached context to fall back on
    with pytest.raises(GLContextError, match="libegl-mesa0"):
        create_context(window=False)


def test_source_has_defines_and_includes():
    src = shaders.source("plant.frag", {"USE_FOG": 1, "TWO_SIDED": True})
    assert src.startswith("#version 330")
    assert "#define USE_FOG 1" in src and "#define TWO_SIDED \n" in src
    assert "vec3 shade(" in src and "#include" not in src
    with pytest.raises(ValueError, match="define name"):
        shaders.source("plant.frag", {"bad name": 1})


def test_missing_shader_file():
    with pytest.raises(shaders.ShaderError, match="nope.frag"):
        shaders.source("nope.frag")


def test_programs_are_cached_per_context(gl_ctx):
    a = shaders.load_program(gl_ctx, "plant.vert", "plant.frag")
    b = shaders.load_program(gl_ctx, "plant.vert", "plant.frag")
    c = shaders.load_program(gl_ctx, "plant.vert", "plant.frag", {"UNUSED_FLAG": 1})
    assert a is b and a is not c


def test_shader_dir_found_from_installed_package():
    # The wheel ships shaders/ as the package cloudforest_shaders.
    import importlib.resources
    files = importlib.resources.files("cloudforest_shaders")
    assert (files / "lighting.glsl").is_file()
    assert (files / "plant.frag").is_file()
