import os
from pathlib import Path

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
