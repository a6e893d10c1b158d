"""Row-blocked distance products: the (N, K) matrices are never held whole.

OpenBLAS runs products this small on one thread; bigger ones with an inner
dimension of 3 to 9 gain nothing from threads and slow down badly when the
cores are busy.  Small blocks also stay in cache.
"""
from __future__ import annotations

import numpy as np

# Distance matrices are computed in row blocks of at most this many multiply-adds.
_BLOCK = 1 << 17


def _block_rows(cols: int, inner: int) -> int:
    return max(64, _BLOCK // max(1, cols * inner))


def _affine(f: np.ndarray, coef: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """``f @ coef + bias`` (N, K), row block by row block."""
    out = np.empty((len(f), coef.shape[1]))
    step = _block_rows(coef.shape[1], f.shape[1])
    for s in range(0, len(f), step):
        np.matmul(f[s:s + step], coef, out=out[s:s + step])
    out += bias
    return out


def _affine_argmin(f: np.ndarray, coef: np.ndarray, bias: np.ndarray) -> np.ndarray:
    """Row-wise argmin of ``f @ coef + bias`` without holding the (N, K) matrix."""
    if coef.shape[1] == 1:
        return np.zeros(len(f), dtype=np.int64)
    out = np.empty(len(f), dtype=np.int64)
    step = _block_rows(coef.shape[1], f.shape[1])
    for s in range(0, len(f), step):
        d = f[s:s + step] @ coef
        d += bias
        out[s:s + step] = np.argmin(d, 1)
    return out


def _sq_dists(x: np.ndarray, c: np.ndarray, xx: np.ndarray) -> np.ndarray:
    """(N, K) squared distances between rows of ``x`` (with ``xx = |x|^2``) and centres ``c``."""
    d = _affine(x, -2.0 * c.T, np.einsum("ij,ij->i", c, c))
    d += xx[:, None]
    np.maximum(d, 0.0, out=d)
    return d


def _nearest(x: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Index of the nearest centre for each row of ``x``."""
    return _affine_argmin(x, -2.0 * c.T, np.einsum("ij,ij->i", c, c))
