"""Compact plant files: 16-bit vertices within stated tolerances, exact indices and textures, fewer bytes."""
import numpy as np
import pytest

from shared.plant.generator import generate
from shared.plant.mesh_codec import Q, decode_mesh, encode_mesh, oct_decode, oct_encode
from shared.plant.model import COMPACT_VERSION, FORMAT_VERSION, PlantModel
from shared.wire import npzio


def header_version(data: bytes) -> int:
    import json
    return json.loads(bytes(npzio.loads(data)["header"]).decode())["version"]


@pytest.fixture(scope="module")
def model():
    return generate("oak", seed=1, detail=0.2)


def unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def turn_degrees(a, b):
    """Angle between rows, in float64 (arccos of a float32 dot floors at 0.02 degrees)."""
    a, b = unit(a), unit(b)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), (a * b).sum(1)))


def test_octahedral_normals_turn_by_under_a_hundredth_of_a_degree():
    rng = np.random.default_rng(0)
    n = unit(np.vstack([rng.standard_normal((20000, 3)), np.eye(3), -np.eye(3), [[1, -1, 1], [-1, -1, -1]]]))
    back = oct_decode(oct_encode(n))
    assert turn_degrees(back, n).max() < 0.01 and np.allclose(np.linalg.norm(back, axis=1), 1, atol=1e-6)
    assert np.sign(back[:, 1])[np.abs(n[:, 1]) > 0.01].tolist() == np.sign(n[:, 1])[np.abs(n[:, 1]) > 0.01].tolist()


def test_compact_model_round_trips_within_tolerance(model):
    exact, compact = model.to_bytes(), model.to_bytes(compact=True)
    assert header_version(exact) == FORMAT_VERSION and header_version(compact) == COMPACT_VERSION
    assert len(compact) < 0.6 * len(exact)
    back = PlantModel.from_bytes(compact)
    ext = model.positions.max(0) - model.positions.min(0)
    # half a code step of the bounds, plus float32 rounding of the result
    assert (np.abs(back.positions - model.positions) <= ext / (2 * Q) + 1e-6 * np.abs(model.positions).max()).all()
    assert turn_degrees(back.normals, model.normals).max() < 0.01
    uext = model.uvs.max(0) - model.uvs.min(0)
    assert (np.abs(back.uvs - model.uvs) <= uext / (2 * Q) + 1e-6 * np.abs(model.uvs).max()).all()
    np.testing.assert_array_equal(back.triangles, model.triangles)
    for k in ("material", "branch", "parent", "level", "base", "axis"):
        assert getattr(back, k).tobytes() == getattr(model, k).tobytes(), k
    for a, b in zip(model.materials, back.materials):
        assert a.texture.tobytes() == b.texture.tobytes() and (a.name, a.kind, a.specular) == (b.name, b.kind, b.specular)
    assert PlantModel.from_bytes(exact).content_hash() == model.content_hash()


def test_flat_and_empty_meshes_encode():
    """An axis with no extent (a flat fern frond, a plane) and a mesh with no triangles stay finite."""
    pos = np.array([[0.0, 1.0, 2.0], [1.0, 1.0, 2.0], [0.0, 1.0, 3.0]])
    out = decode_mesh(encode_mesh(pos, np.tile([0.0, 1.0, 0.0], (3, 1)), np.zeros((3, 2)), np.array([[0, 1, 2]])))
    np.testing.assert_allclose(out["positions"], pos, atol=1e-5)
    assert np.isfinite(out["uvs"]).all() and out["triangles"].tolist() == [[0, 1, 2]]
    empty = decode_mesh(encode_mesh(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 2)), np.zeros((0, 3), int)))
    assert empty["positions"].shape == (0, 3) and empty["triangles"].shape == (0, 3)


def corrupt(data: bytes, **changes) -> bytes:
    z = dict(npzio.loads(data))
    for k, v in changes.items():
        if v is None:
            z.pop(k)
        else:
            z[k] = v
    return npzio.dumps(z)


def test_corrupt_compact_files_are_value_errors():
    good = generate("fern").to_bytes(compact=True)
    z = npzio.loads(good)
    delta = z["triangles.delta"].copy()
    delta[-1] += 10 ** 6
    cases = {
        "triangles index vertices": {"triangles.delta": delta},
        "not a multiple of 3": {"triangles.delta": z["triangles.delta"][:-1]},
        "lacks 'normals.oct'": {"normals.oct": None},
        "must match positions": {"uvs.q": z["uvs.q"][:-1]},
        r"positions.q is float32": {"positions.q": z["positions.q"].astype(np.float32)},
        "positions.bounds is": {"positions.bounds": np.zeros((3, 3), np.float32)},
        "not finite": {"uvs.bounds": np.full((2, 2), np.nan, np.float32)},
        "corrupt texture|texture is": {"texture_0.webp": z["texture_0.webp"][:50]},
    }
    for message, change in cases.items():
        with pytest.raises(ValueError, match=message):
            PlantModel.from_bytes(corrupt(good, **change))
    with pytest.raises(ValueError, match="corrupt cloudforest plant file"):
        PlantModel.from_bytes(corrupt(good, **{"texture_0.webp": None}))
    with pytest.raises(ValueError, match="not a cloudforest plant file"):
        PlantModel.from_bytes(good[: len(good) // 2])
