import os
from pathlib import Path

import numpy as np
import pytest

from client.local_server import LocalServer

MODELS = Path(__file__).resolve().parents[2] / "shared" / "models" / "ez-tree"


@pytest.fixture(scope="session")
def gl_ctx():
    """One headless EGL context for the whole run (llvmpipe without a GPU)."""
    from shared.gl.context import create_context

    ctx = create_context(window=False)
    yield ctx


@pytest.fixture(scope="session")
def bake_oak_horizon(gl_ctx):
    """bake_oak_horizon(n, seed, detail, atlas, texels): the horizon slices (3 + 3) of a 50 m tile
    of ``n`` oaks placed at random, their coarse 6-billboard cloud in an ``atlas``-texel atlas."""
    from server.bake.cloud_baker import build_cloud
    from server.bake.horizon import bake_horizon_tile
    from shared.plant.generator import generate
    from shared.render.passes.far_tiles import FarTilePass
    from shared.world.far_tile import merge_far_tile

    def bake(n: int, seed: int, detail: float, atlas: int, texels: int):
        clouds = [build_cloud(generate("oak", detail=detail), ctx=gl_ctx, n_billboards=6, atlas_size=atlas)]
        rng = np.random.default_rng(seed)
        pos = np.column_stack([rng.uniform(0, 50, n), np.zeros(n), rng.uniform(0, 50, n)])
        tile = merge_far_tile(clouds, pos, rng.uniform(0, 2 * np.pi, n), rng.uniform(0.7, 1.2, n), np.zeros(n, int))
        fp = FarTilePass(gl_ctx, clouds)
        try:
            return bake_horizon_tile(gl_ctx, fp, tile, level=0, k=3, texels=texels)
        finally:
            fp.release_all()
    return bake


@pytest.fixture(scope="session")
def ez_tree_dir():
    if not MODELS.is_dir():
        pytest.skip(f"test models not found at {MODELS}")
    return MODELS


# ---- a real cloudforest-server on a loopback port, as a child process ----


class Server(LocalServer):
    """The suite's server: world mixed-300 by default, its log in the cache folder, warnings only."""

    def __init__(self, cache_dir, world="mixed-300", port=None):
        self.cache_dir = cache_dir
        super().__init__(os.path.join(cache_dir, "server.log"), world=world, cache=cache_dir, port=port,
                         start_timeout=30, stop_timeout=10)

    def health(self, timeout: float = 5.0) -> dict:
        return super().health(timeout)


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = Server(str(tmp_path_factory.mktemp("cache")))
    yield s
    s.stop()
