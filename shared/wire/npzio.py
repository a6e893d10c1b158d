"""Deterministic .npz bytes: the same arrays always give the same bytes.

``numpy.savez`` stamps each zip entry with the current time, so two bakes of
one asset would differ; content-addressed assets should not.
"""
from __future__ import annotations

import io
import os
import re
import threading
import zipfile
from pathlib import Path

import numpy as np

_EPOCH = (1980, 1, 1, 0, 0, 0)


def dumps(arrays: dict, compress: bool = True) -> bytes:
    buf = io.BytesIO()
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(buf, "w", compression=method) as zf:
        for name in sorted(arrays):
            info = zipfile.ZipInfo(name + ".npy", date_time=_EPOCH)
            info.compress_type = method
            info.external_attr = 0o644 << 16
            with zf.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(arrays[name]), allow_pickle=False)
    return buf.getvalue()


# numpy parses each .npy header with ast.literal_eval, and CPython 3.11's AST validator keeps its
# recursion depth per interpreter, not per thread: parsing while another thread compiles (a module
# imported from source, as under PYTHONDONTWRITEBYTECODE) can fail with "SystemError: AST
# constructor recursion depth mismatch". The client's decoder threads did, and a tile that failed
# to decode was never drawn. So the headers of the arrays this project writes (a plain dtype, a
# shape) are read here without the AST; anything else goes through numpy, one reader at a time.
_HEADER = re.compile(r"^\{'descr': '([<>|=]?[a-zA-Z]\d*)', 'fortran_order': (True|False), "
                     r"'shape': \(((?:\d+, ?)*\d*)\), \}\s*$")
_READ_LOCK = threading.Lock()


class NpzArrays(dict):
    """The arrays of an .npz, read: name -> array, with ``files`` as numpy's NpzFile has it."""

    @property
    def files(self) -> list:
        return list(self)


def _read_npy(raw: bytes) -> np.ndarray:
    if raw[:6] != b"\x93NUMPY":
        raise ValueError("not a .npy member")
    major = raw[6]
    if major == 1:
        n, start = int.from_bytes(raw[8:10], "little"), 10
    elif major in (2, 3):
        n, start = int.from_bytes(raw[8:12], "little"), 12
    else:
        raise ValueError(f"unknown .npy version {major}")
    m = _HEADER.match(raw[start:start + n].decode("latin1"))
    if m is None:
        with _READ_LOCK:
            return np.lib.format.read_array(io.BytesIO(raw), allow_pickle=False)
    dtype = np.dtype(m.group(1))
    if dtype.hasobject:
        raise ValueError("object arrays are never read")
    shape = tuple(int(v) for v in m.group(3).replace(" ", "").split(",") if v)
    count = int(np.prod(shape)) if shape else 1
    data = np.frombuffer(raw, dtype, count=count, offset=start + n)
    return data.reshape(shape, order="F" if m.group(2) == "True" else "C").copy()


def loads(data: bytes) -> NpzArrays:
    """Every array of the .npz ``data`` (name -> array); never unpickles."""
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        return NpzArrays((info.filename[:-4] if info.filename.endswith(".npy") else info.filename,
                          _read_npy(zf.read(info))) for info in zf.infolist())


def write_atomic(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename: never half a file."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_bytes(data)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path
