"""Where a frame's time goes, pass by pass: wall and CPU time, fragments and draws.

On a CPU rasteriser the fragments cost the time, so each pass is bracketed by
GL query objects: fragment shader invocations (everything rasterised, discarded
or not) and samples passed (what survived the alpha and depth tests). The GL
work of a pass is forced to finish at both ends, so the times are the pass's
own; that serialisation makes a profiled frame a little slower than a plain one.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import time
from contextlib import contextmanager
from dataclasses import dataclass

import moderngl

GL_FRAGMENT_SHADER_INVOCATIONS = 0x82F4  # ARB_pipeline_statistics_query, core in GL 4.6
GL_SAMPLES_PASSED = 0x8914
GL_QUERY_RESULT = 0x8866


@dataclass
class PassCost:
    """One pass of one frame. Fragment counts are totals; divide by pixels for per-pixel figures."""

    wall_ms: float = 0.0
    cpu_ms: float = 0.0
    fragments: int = 0       # fragment shader invocations (-1 where the driver cannot count them)
    passed: int = 0          # samples that passed the alpha and depth tests
    draw_calls: int = 0
    triangles: int = 0


def _gl():
    for name in ("GL", "OpenGL"):
        path = ctypes.util.find_library(name)
        if path:
            lib = ctypes.CDLL(path)
            if hasattr(lib, "glBeginQuery") and hasattr(lib, "glGetQueryObjectui64v"):
                return lib
    return None


class PassProfiler:
    """Collects a :class:`PassCost` per named pass; :meth:`section` brackets one pass."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self.passes: dict[str, PassCost] = {}
        self._lib = _gl()
        self._queries = None
        if self._lib is not None:
            self._queries = (ctypes.c_uint * 2)()
            self._lib.glGenQueries(2, self._queries)
            self._lib.glGetError()

    def reset(self) -> None:
        """Forget the previous frame's numbers."""
        self.passes = {}

    @contextmanager
    def section(self, name: str):
        """Measure the GL work issued inside the block; yields the pass's :class:`PassCost`."""
        cost = self.passes.setdefault(name, PassCost())
        self.ctx.finish()
        w0, c0 = time.perf_counter(), time.process_time()
        lib, q = self._lib, self._queries
        if lib is not None:
            lib.glBeginQuery(GL_FRAGMENT_SHADER_INVOCATIONS, q[0])
            lib.glBeginQuery(GL_SAMPLES_PASSED, q[1])
        try:
            yield cost
        finally:
            if lib is not None:
                lib.glEndQuery(GL_SAMPLES_PASSED)
                lib.glEndQuery(GL_FRAGMENT_SHADER_INVOCATIONS)
            self.ctx.finish()
            cost.wall_ms += (time.perf_counter() - w0) * 1e3
            cost.cpu_ms += (time.process_time() - c0) * 1e3
            if lib is not None:
                r = ctypes.c_uint64()
                lib.glGetQueryObjectui64v(q[0], GL_QUERY_RESULT, ctypes.byref(r))
                cost.fragments += int(r.value)
                lib.glGetQueryObjectui64v(q[1], GL_QUERY_RESULT, ctypes.byref(r))
                cost.passed += int(r.value)
            else:
                cost.fragments = cost.passed = -1

    def release(self) -> None:
        """Delete the GL query objects."""
        if self._lib is not None and self._queries is not None:
            self._lib.glDeleteQueries(2, self._queries)
            self._queries = None


class NoProfiler:
    """The default: sections cost nothing and record into a throwaway PassCost."""

    @contextmanager
    def section(self, name: str):
        """A no-op section yielding a throwaway PassCost."""
        yield PassCost()
