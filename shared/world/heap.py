"""Keeping freed memory in the process for numpy's next temporaries.

Placement and terrain noise run on arrays of 0.1 to 2 MiB that each live
for one numpy call. By default glibc hands memory back to the kernel as soon
as more than M_TRIM_THRESHOLD is free at the top of its heap, and maps arrays
above M_MMAP_THRESHOLD afresh, so the next array of that size is faulted in
again page by page, zeroed by the kernel: measured on the shared 2-core VM,
20 to 70 ms of system time per world of plants_in_tile (tens of thousands of
minor faults, see bench/bench_placement.py). :func:`keep_freed_memory`
raises both thresholds once per process, so up to TRIM_BYTES of freed memory
stays mapped and is handed to the next temporary instead.
"""
from __future__ import annotations

import ctypes
import functools
import sys

__all__ = ["keep_freed_memory", "TRIM_BYTES", "MMAP_BYTES"]

# mallopt parameter numbers of glibc's malloc.h.
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
TRIM_BYTES = 64 << 20   # freed memory kept mapped at the top of the heap
MMAP_BYTES = 32 << 20   # arrays below this come from the heap (glibc's largest allowed value)


@functools.cache
def keep_freed_memory() -> bool:
    """Raise glibc's trim and mmap thresholds, once per process.

    Returns whether they were set (False where the C library is not glibc,
    which then keeps its own policy). Setting either turns off glibc's
    dynamic thresholds, which is why both are set.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None)  # the C library the interpreter already uses
    except OSError:
        return False
    mallopt = getattr(libc, "mallopt", None)
    gnu = getattr(libc, "gnu_get_libc_version", None)
    if mallopt is None or gnu is None:  # musl and others: leave their allocator alone
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_BYTES)) and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_BYTES))
