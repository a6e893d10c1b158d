"""Fixtures for servers started with their own options; import them into a test module (not a conftest:
another conftest would shadow the suite's for `from conftest import ...`)."""
import pytest

from client.local_server import LocalServer


@pytest.fixture
def start(tmp_path):
    """start(*serve_options, workers=1, cache=None): a real server with its own (fresh unless
    given) cache; every server started is stopped at the end of the test."""
    started = []

    def make(*args, workers=1, world="mixed-300", cache=None):
        cache = cache or tmp_path / "cache"
        s = LocalServer(tmp_path / f"server-{len(started)}.log", world=world, cache=cache, workers=workers,
                        start_timeout=30, stop_timeout=10, args=tuple(args))
        s.cache_dir = str(cache)
        started.append(s)
        return s

    yield make
    for s in started:
        s.stop()


@pytest.fixture
def fresh_server(start):
    return start()
