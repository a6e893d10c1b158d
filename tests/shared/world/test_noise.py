"""Fractal noise and hashing: values independent of how points are batched."""
import numpy as np
import pytest

from shared.world import noise
from shared.world.hashing import hash_ints
from shared.world.noise import fbm


@pytest.mark.parametrize("grad", [False, True])
@pytest.mark.parametrize("octaves", [1, 4, 5])
def test_fbm_of_a_point_does_not_depend_on_its_batch(grad, octaves):
    rng = np.random.default_rng(octaves)
    # A tile's few points go through all octaves at once; among many close
    # points, one octave at a time from a hashed lattice table; among
    # scattered ones, hashing each corner: all must agree bit for bit.
    x, z = rng.uniform(1000.0, 1050.0, 300), rng.uniform(-3000.0, -2950.0, 300)
    assert octaves * x.size <= noise._POINTS
    cx, cz = rng.uniform(1000.0, 1200.0, noise._POINTS), rng.uniform(-3000.0, -2800.0, noise._POINTS)
    sx, sz = rng.uniform(-1e7, 1e7, (2, noise._POINTS))
    # ... and a batch big enough to run in spans of points, x among the last.
    bx, bz = rng.uniform(1000.0, 1200.0, 2 * noise._SPAN + 7), rng.uniform(-3000.0, -2800.0, 2 * noise._SPAN + 7)
    alone = fbm(17, x, z, 90.0, octaves, grad=grad)
    for ox, oz in ((cx, cz), (sx, sz), (bx, bz)):
        many = fbm(17, np.concatenate([ox, x]), np.concatenate([oz, z]), 90.0, octaves, grad=grad)
        for a, b in zip(alone if grad else (alone,), many if grad else (many,)):
            np.testing.assert_array_equal(b[ox.size:], a)
    one = [fbm(17, x[k], z[k], 90.0, octaves, grad=grad) for k in (0, 151, 299)]
    for k, v in zip((0, 151, 299), one):
        np.testing.assert_array_equal(v[0] if grad else v, (alone[0] if grad else alone)[k])


def test_hash_ints_takes_one_key_per_element():
    keys = np.array([3, 2**63 + 5, 3, 77], np.uint64)
    i, k = np.array([0, 1, -4, 9]), np.array([5, 5, 6, -2])
    each = [hash_ints(int(key), i[n:n + 1], k[n:n + 1])[0] for n, key in enumerate(keys)]
    np.testing.assert_array_equal(hash_ints(keys, i, k), each)
    assert hash_ints(keys, i, k)[0] != hash_ints(keys, i, k)[2]  # same key, other cell
