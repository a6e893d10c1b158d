"""npz bytes: deterministic, read back exactly, and read without the AST for this project's arrays."""
import ast
import io
import zipfile

import numpy as np
import pytest

from shared.wire import npzio

ARRAYS = {"f": np.arange(12, dtype=np.float32).reshape(3, 4), "empty": np.zeros((2, 0, 3), np.uint8),
          "fortran": np.asfortranarray(np.arange(6).reshape(2, 3)), "scalar": np.array(2.5),
          "big_endian": np.array([1, 2], ">i4"), "text": np.array(["ab", "c"]), "flags": np.ones((4, 5), bool),
          "record": np.zeros(3, [("x", "f4"), ("y", "i2")])}


def test_round_trip_matches_numpy():
    data = npzio.dumps(ARRAYS)
    assert data == npzio.dumps(ARRAYS), "the same arrays must give the same bytes"
    z, ref = npzio.loads(data), np.load(io.BytesIO(data))
    assert sorted(z.files) == sorted(ARRAYS)
    for k, v in ARRAYS.items():
        assert z[k].dtype == v.dtype and z[k].shape == v.shape and np.array_equal(z[k], v) and np.array_equal(z[k], ref[k])
        assert z[k].flags.writeable, "arrays are copies, not views of the bytes"


def test_plain_arrays_are_read_without_the_ast(monkeypatch):
    """numpy's header parser (ast.literal_eval) can fail while another thread compiles (CPython 3.11)."""
    def no_ast(*a, **k):
        raise AssertionError("ast.literal_eval called")
    monkeypatch.setattr(ast, "literal_eval", no_ast)
    plain = {k: v for k, v in ARRAYS.items() if k != "record"}
    z = npzio.loads(npzio.dumps(plain))
    assert all(np.array_equal(z[k], v) for k, v in plain.items())


@pytest.mark.parametrize("damage", ["truncated", "not_zip", "bad_magic"])
def test_damaged_bytes_raise(damage):
    data = npzio.dumps({"f": np.arange(100, dtype=np.float32)})
    if damage == "truncated":
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            zf.writestr("f.npy", zipfile.ZipFile(io.BytesIO(data)).read("f.npy")[:-40])
        data = buf.getvalue()
    elif damage == "not_zip":
        data = b"hello" * 20
    else:
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            zf.writestr("f.npy", b"\x00NUMPY" + b"\x00" * 60)
        data = buf.getvalue()
    with pytest.raises((ValueError, zipfile.BadZipFile)):
        npzio.loads(data)
