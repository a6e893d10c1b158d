"""Integer hashing: the one source of randomness of the world.

Nothing here keeps state: every hash is a pure function of its key and
integers, so the server and any number of clients agree on every value
drawn from it. :func:`derive_key` gives each purpose (terrain octave, species
rule, mask) its own 64-bit key from the world seed; :func:`hash_ints` hashes
integer arrays (lattice points, grid cells) under such a key, and
:func:`mix64` lets callers derive further streams from a hash.
"""
from __future__ import annotations

import hashlib
import struct

import numpy as np

from shared.world.jit import kernel

__all__ = [
    "GOLDEN",
    "derive_key",
    "hash1",
    "hash_ints",
    "mix1",
    "mix64",
]

_MASK64 = (1 << 64) - 1
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
# 2**64 / golden ratio: multiplying by it spreads neighbouring integers apart
# before each splitmix64 round (the increment of splitmix64).
GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_S30, _S27, _S31 = np.uint64(30), np.uint64(27), np.uint64(31)


def _mix_py(h: int) -> int:
    """splitmix64 finaliser on a Python int (for scalar keys, no overflow warnings)."""
    h &= _MASK64
    h = ((h ^ (h >> 30)) * 0xBF58476D1CE4E5B9) & _MASK64
    h = ((h ^ (h >> 27)) * 0x94D049BB133111EB) & _MASK64
    return h ^ (h >> 31)


def derive_key(*parts: int | float | str) -> int:
    """A 64-bit key from a sequence of ints, floats (by their IEEE bits) or strings.

    Used to give every purpose (terrain octave, species, mask) its own
    independent hash stream from the one world seed.
    """
    h = 0x243F6A8885A308D3
    for p in parts:
        if isinstance(p, bool) or not isinstance(p, (int, float, str, np.integer, np.floating)):
            raise ValueError(f"derive_key: unsupported part {p!r}")
        if isinstance(p, str):
            v = int.from_bytes(hashlib.blake2b(p.encode("utf-8"), digest_size=8).digest(), "little")
        elif isinstance(p, (float, np.floating)):
            v = struct.unpack("<Q", struct.pack("<d", float(p) + 0.0))[0]  # +0.0: -0.0 == 0.0
        else:
            v = int(p) & _MASK64
        h = _mix_py(h ^ _mix_py(v + 0x9E3779B97F4A7C15))
    return h


def mix64(h: np.ndarray) -> np.ndarray:
    """splitmix64 finaliser, in place on a uint64 array (wraps silently); returns it."""
    t = h >> _S30  # one scratch array for the three shifts: a third of the memory traffic
    h ^= t
    h *= _M1
    np.right_shift(h, _S27, out=t)
    h ^= t
    h *= _M2
    np.right_shift(h, _S31, out=t)
    h ^= t
    return h


def hash_ints(key: int | np.ndarray, *ints: np.ndarray) -> np.ndarray:
    """64-bit hash of ``key`` and integer arrays (broadcast together).

    key: Python int in [0, 2**64), or a uint64 array broadcast with the ints
    (one key per element: several streams hashed in one call). ints: integer
    arrays of any broadcastable shapes (negative values are fine: they wrap
    to uint64). Returns a uint64 array of the broadcast shape (at least 1-d,
    so numpy never warns about scalar overflow). Each input goes through a
    full splitmix64 round, so neighbouring integers give unrelated hashes.
    Each round runs at the shape broadcast so far, so hashing a grid from its
    row and column indices costs one full-size round, not two.
    """
    if not ints:
        raise ValueError("hash_ints needs at least one integer array")
    arrs = [np.atleast_1d(np.asarray(v)) for v in ints]
    for a in arrs:
        if a.dtype.kind not in "iu":
            raise ValueError(f"hash_ints: integer arrays required, got dtype {a.dtype}")
    k = key if isinstance(key, np.ndarray) and key.dtype == np.uint64 else np.uint64(key & _MASK64)
    h = mix64(arrs[0].astype(np.uint64) * GOLDEN ^ k)
    for a in arrs[1:]:
        h = mix64(h ^ a.astype(np.uint64) * GOLDEN)
    return h


# Scalar forms for the compiled kernels: the same uint64 operations as mix64
# and hash_ints (every operand uint64: numba would promote a mix of uint64
# and int64 to float64).

@kernel
def mix1(h):
    """:func:`mix64` of one uint64."""
    h ^= h >> _S30
    h *= _M1
    h ^= h >> _S27
    h *= _M2
    return h ^ (h >> _S31)


@kernel
def hash1(key, i):
    """hash_ints(key, i) of one uint64 key and int64 i."""
    return mix1(np.uint64(i) * GOLDEN ^ key)

