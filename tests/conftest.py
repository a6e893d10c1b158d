import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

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


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    def __init__(self, cache_dir, world="mixed-300", port=None):
        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.ws_url = f"ws://127.0.0.1:{self.port}/ws"
        self.cache_dir = cache_dir
        os.makedirs(cache_dir, exist_ok=True)
        self.log = open(os.path.join(cache_dir, "server.log"), "w")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "server.cli", "serve", "--port", str(self.port), "--cache", str(cache_dir),
             "--world", world, "--log-level", "warning"], stdout=self.log, stderr=subprocess.STDOUT)
        deadline = time.time() + 30
        while time.time() < deadline:
            try:
                if httpx.get(self.url + "/api/health", timeout=1).status_code == 200:
                    return
            except httpx.HTTPError:
                time.sleep(0.2)
        self.stop()
        raise RuntimeError("server did not start: " + open(self.log.name).read())

    def health(self) -> dict:
        return httpx.get(self.url + "/api/health", timeout=5).json()

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        self.log.close()


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    s = Server(str(tmp_path_factory.mktemp("cache")))
    yield s
    s.stop()
