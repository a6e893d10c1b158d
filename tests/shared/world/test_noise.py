"""Fractal noise and hashing: values independent of how points are batched."""
import numpy as np
import pytest

from shared.world import noise
from shared.world.hashing import GOLDEN, derive_key, hash1, hash_ints, mix1, mix64
from shared.world.noise import fbm


@pytest.mark.parametrize("grad", [False, True])
@pytest.mark.parametrize("octaves", [1, 4, 5])
def test_fbm_of_a_point_does_not_depend_on_its_batch(grad, octaves):
    rng = np.random.default_rng(octaves)
    # Points sharing few lattice points (a tile's few, or many close ones)
    # read each octave's lattice from a hashed table; scattered ones hash
    # each corner: all must agree bit for bit, whatever the batch.
    n = 10000
    x, z = rng.uniform(1000.0, 1050.0, 300), rng.uniform(-3000.0, -2950.0, 300)
    cx, cz = rng.uniform(1000.0, 1200.0, n), rng.uniform(-3000.0, -2800.0, n)
    sx, sz = rng.uniform(-1e7, 1e7, (2, n))
    assert (2e7 / 90.0) ** 2 > max(noise._TABLE, n + x.size)  # so these hash per corner
    # ... and a big batch of close points, x among the last.
    bx, bz = rng.uniform(1000.0, 1200.0, 32775), rng.uniform(-3000.0, -2800.0, 32775)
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


def test_scalar_hashes_of_the_kernels_match_hash_ints():
    key = 2**63 + 12345
    i, k = np.array([-5, 0, 7, 2**40, -(2**62)]), np.array([3, -1, 0, 9, 2**33])
    np.testing.assert_array_equal([hash1(np.uint64(key), v) for v in i], hash_ints(key, i))
    h = hash_ints(key, i, k)
    kg = k.astype(np.uint64) * GOLDEN
    np.testing.assert_array_equal([mix1(hash1(np.uint64(key), a) ^ g) for a, g in zip(i, kg)], h)
    np.testing.assert_array_equal([mix1(v) for v in h], mix64(h.copy()))


def test_one_octave_is_the_float32_formula_bit_for_bit():
    """The compiled octave against the formula in numpy's IEEE float32 and
    float64 operations: a fused multiply-add, reassociation or a float64
    intermediate in the kernel would change some of these values."""
    rng = np.random.default_rng(3)
    x, z = rng.uniform(-500.0, 500.0, (2, 20000))
    wl = 37.0
    px, pz = x * (1.0 / wl), z * (1.0 / wl)
    fx0, fz0 = np.floor(px), np.floor(pz)
    fx, fz = (px - fx0).astype(np.float32), (pz - fz0).astype(np.float32)
    ix, iz = fx0.astype(np.int64), fz0.astype(np.int64)
    key = derive_key(5, 0)  # the first octave's key of fbm under key 5
    def corner(di, dk, ux, uz):
        g = (hash_ints(key, ix + di, iz + dk) >> np.uint64(61)).astype(np.intp)
        return noise._GX[g] * ux + noise._GZ[g] * uz
    one = np.float32(1)
    n00, n10 = corner(0, 0, fx, fz), corner(1, 0, fx - one, fz)
    n01, n11 = corner(0, 1, fx, fz - one), corner(1, 1, fx - one, fz - one)
    def fade(t):
        return ((t * t) * t) * (((t * np.float32(6) - np.float32(15)) * t) + np.float32(10))
    u, v = fade(fx), fade(fz)
    a = n00 + u * (n10 - n00)
    n = a + v * ((n01 + u * (n11 - n01)) - a)
    np.testing.assert_array_equal(fbm(5, x, z, wl), n.astype(np.float64) * np.sqrt(2.0))
