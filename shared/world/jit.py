"""Compiled loops of the world: one decorator, and a note while they compile.

The placement and noise kernels fuse what numpy would run as dozens of
passes over large temporaries (hash rounds, dart tests, noise octaves) into
one loop per point, so they run at the speed of the arithmetic rather than
of memory. They are compiled by Numba with IEEE semantics (``fastmath``
off: no reassociation and no contraction of a * b + c into fused
multiply-adds), so each value comes from the same float32 / float64
operations, in the same order, as the numpy expressions they replace, and
positions are the same bit for bit on every machine.

Compiled code is cached on disk (``cache=True``: beside the sources, or
under ``NUMBA_CACHE_DIR``), so only the first process on a machine, or the
first after a change of the kernels, compiles them; server, bake workers
(spawned, not forked) and the command line tools then load them in
milliseconds. That first compile takes seconds, so it is announced on
stderr when it starts and timed when it ends, rather than stalling a command
silently.
"""
from __future__ import annotations

import sys
import time

import numba
from numba.core import event

__all__ = ["kernel"]


def kernel(fn):
    """``fn`` compiled to machine code on its first call (IEEE float maths, cached on disk)."""
    return numba.njit(cache=True, fastmath=False, nogil=True)(fn)


class _CompileNote(event.Listener):
    """Writes one line to stderr when the first of the world's kernels starts
    compiling, and one when the outermost compile ends; cache hits compile
    nothing, so they never fire."""

    def __init__(self):
        self.depth = 0
        self.start = 0.0

    @staticmethod
    def _ours(ev) -> bool:
        return getattr(ev.data["dispatcher"].py_func, "__module__", "").startswith("shared.")

    def on_start(self, ev):
        if not self._ours(ev):
            return
        if self.depth == 0:
            self.start = time.perf_counter()
            fn = ev.data["dispatcher"].py_func
            print(f"cloudforest: compiling {fn.__module__}.{fn.__qualname__} "
                  "(once per machine, cached afterwards)...", file=sys.stderr, flush=True)
        self.depth += 1

    def on_end(self, ev):
        if not self._ours(ev):
            return
        self.depth -= 1
        if self.depth == 0:
            print(f"cloudforest: compiled in {time.perf_counter() - self.start:.1f} s", file=sys.stderr, flush=True)


event.register("numba:compile", _CompileNote())
