"""A cloud file's encoded atlases: shared alpha stored once, exact modes untouched, corrupt headers refused."""
import json

import numpy as np
import pytest

from shared.cloud.asset import BillboardCloud
from shared.cloud.dither import dither_alpha
from shared.cloud.params import CLOUD_CODECS
from shared.wire import npzio


def synthetic_cloud(size=64, seed=0) -> BillboardCloud:
    """Two billboards over a blobby coverage; every atlas carries the colour's alpha but the normal."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size] / size
    alpha = dither_alpha((np.sin(9 * x) * np.cos(7 * y) + 0.2 * rng.standard_normal((size, size))) > 0.1)
    def atlas(base):
        rgb = np.stack([base + 60 * x, 100 + 80 * y, 60 + 40 * x * y], -1).astype(np.uint8)
        return np.dstack([rgb, alpha])
    normal = np.dstack([np.full((size, size, 2), 128, np.uint8), np.full((size, size), 255, np.uint8),
                        np.where(alpha > 0, 255, 0).astype(np.uint8)])
    corners = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]] * 2, np.float32)
    return BillboardCloud(corners=corners, normals=[[0, 0, 1]] * 2, clusters=[0, 1],
                          rects=[[0, 0, 0.5, 1], [0.5, 0, 1, 1]], color=atlas(40), normal=normal,
                          prelit=atlas(60), back=atlas(20), visibility=atlas(120), meta={"id": "synthetic"})


def files(data: bytes) -> dict:
    return dict(npzio.loads(data))


def header(z: dict) -> dict:
    return json.loads(bytes(z["header"]).decode())


def test_shared_alpha_is_stored_once_and_rebuilt_exactly():
    cloud = synthetic_cloud()
    z = files(cloud.to_bytes(CLOUD_CODECS))
    assert "color.alpha" in z and "normal.alpha" in z
    assert not {"back.alpha", "prelit.alpha", "visibility.alpha"} & set(z)
    assert header(z)["atlases"]["back"]["alpha_of"] == "color"
    back = BillboardCloud.from_bytes(npzio.dumps(z))
    for name in ("color", "normal", "prelit", "back", "visibility"):
        np.testing.assert_array_equal(getattr(back, name)[..., 3], getattr(cloud, name)[..., 3])
    np.testing.assert_array_equal(back.normal, cloud.normal)  # lossless


def test_unequal_alpha_keeps_its_own():
    cloud = synthetic_cloud()
    cloud.prelit[..., 3] = np.where(cloud.prelit[..., 3] > 0, 255, 0)
    z = files(cloud.to_bytes(CLOUD_CODECS))
    assert "prelit.alpha" in z and "alpha_of" not in header(z)["atlases"]["prelit"]
    np.testing.assert_array_equal(BillboardCloud.from_bytes(npzio.dumps(z)).prelit[..., 3], cloud.prelit[..., 3])


def test_exact_file_has_no_encoded_atlases():
    cloud = synthetic_cloud()
    z = files(cloud.to_bytes())
    assert header(z)["atlases"] == {} and all("." not in k for k in z)
    back = BillboardCloud.from_bytes(cloud.to_bytes())
    for name in ("color", "normal", "prelit", "back", "visibility"):
        assert getattr(back, name).tobytes() == getattr(cloud, name).tobytes()


def test_bad_alpha_of_is_a_value_error():
    cloud = synthetic_cloud()
    with pytest.raises(ValueError, match="alpha_of 'visibility'"):  # encoded after color
        cloud.to_bytes({"color": {"quality": 80, "alpha_of": "visibility"}, "visibility": {"quality": 80}})
    with pytest.raises(ValueError, match="alpha_of 'prelit'"):  # not encoded at all
        cloud.to_bytes({"back": {"quality": 80, "alpha_of": "prelit"}})
    z = files(cloud.to_bytes(CLOUD_CODECS))
    h = header(z)
    h["atlases"]["back"]["alpha_of"] = "normal"  # a leaf flag, not the coverage
    z["header"] = np.frombuffer(json.dumps(h).encode(), np.uint8)
    with pytest.raises(ValueError, match="back's alpha_of 'normal'"):
        BillboardCloud.from_bytes(npzio.dumps(z))
    z = files(cloud.to_bytes(CLOUD_CODECS))
    del z["color.alpha"]
    with pytest.raises(ValueError, match="corrupt cloudforest billboard-cloud file"):
        BillboardCloud.from_bytes(npzio.dumps(z))
