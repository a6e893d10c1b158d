"""Fixtures for servers started with their own options; import them into a test module (not a conftest:
another conftest would shadow the suite's for `from conftest import ...`)."""
import os
import signal
import subprocess
import time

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


def children(pid):
    """The pids of ``pid``'s direct children."""
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True, check=False).stdout
    return [int(p) for p in out.split()]


def descendants(pid):
    """The pids of ``pid``'s children, their children, and so on."""
    out, todo = [], [pid]
    while todo:
        kids = children(todo.pop())
        out += kids
        todo += kids
    return out


def alive(pid):
    """Whether ``pid`` runs (a zombie does not)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def kill_and_outlived(server, pids, timeout):
    """kill -9 ``server``'s process, wait up to ``timeout`` s for ``pids`` to exit; the ones still alive."""
    os.kill(server.pid, signal.SIGKILL)
    server.proc.wait(5)
    deadline = time.time() + timeout
    while any(alive(p) for p in pids) and time.time() < deadline:
        time.sleep(0.2)
    return [p for p in pids if alive(p)]
