"""The distributed pre-bake on a real ``dask.distributed.LocalCluster`` of two worker processes:
the same asset ids and bytes as the local pre-bake, a worker killed mid-run survived, progress shown.

A one-species world on a single base tile keeps it small: the species' model and cloud chain,
then that tile's far and horizon asset. Skipped when dask.distributed is not installed (it is
the ``cluster`` extra, which scripts/setup.sh installs).
"""
import hashlib
import os
import signal
import threading
import time
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")
import dask  # noqa: E402  (installed with distributed)

from server.cache import AssetCache  # noqa: E402
from server.prebake import prebake  # noqa: E402
from shared.world.spec import SpeciesRule, TerrainSpec, WorldSpec  # noqa: E402

WORLD = WorldSpec("dask-tiny", seed=11, extent=(-50.0, -50.0, 0.0, 0.0), tile_size=50.0,
                  terrain=TerrainSpec(amplitude=4.0, wavelength=200.0, octaves=2),
                  species=(SpeciesRule("hazel", 600.0, 1.5),))


def cache_files(root: Path) -> dict[str, str]:
    """asset file name -> content digest."""
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in Path(root).glob("*/*") if p.is_file()}


@pytest.fixture(scope="module")
def local_bake(tmp_path_factory):
    root = tmp_path_factory.mktemp("local") / "cache"
    summary = prebake(WORLD, AssetCache(root), levels=(0,), workers=2)
    assert summary["failed"] == 0 and summary["baked"] == summary["assets"], summary
    return root, summary


@pytest.fixture(scope="module")
def cluster():
    # Worker processes (not threads), started with "spawn": a process forked after an EGL
    # context exists hangs at its first GL call (dask's default method; pinned here on purpose).
    with dask.config.set({"distributed.worker.multiprocessing-method": "spawn"}):
        with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                      dashboard_address=None, silence_logs=40) as c:
            yield c


def kill_a_busy_worker_once_baking(cluster, cache_root: Path, killed: list, timeout: float = 60.0):
    """When the first asset lands in the cache, SIGKILL a worker that has bakes assigned; record its pid."""
    with distributed.Client(cluster) as c:
        pids = c.run(os.getpid)
        deadline = time.time() + timeout
        while time.time() < deadline and not list(cache_root.glob("*/*")):
            time.sleep(0.05)
        busy = [w for w, keys in c.processing().items() if keys]
        if busy:
            os.kill(pids[busy[0]], signal.SIGKILL)
            killed.append(pids[busy[0]])


def test_dask_prebake_matches_the_local_one_and_survives_a_killed_worker(local_bake, cluster, tmp_path, capsys):
    local_root, local_summary = local_bake
    root = tmp_path / "cache"
    killed = []
    watcher = threading.Thread(target=kill_a_busy_worker_once_baking, args=(cluster, root, killed), daemon=True)
    watcher.start()
    summary = prebake(WORLD, AssetCache(root), levels=(0,), dask=cluster.scheduler_address)
    watcher.join(timeout=5)
    err = capsys.readouterr().err
    assert killed, "the watcher found no busy worker to kill"
    assert summary["failed"] == 0 and summary["baked"] == local_summary["assets"], summary
    assert summary["assets"] == local_summary["assets"] == 7  # model, 4 clouds of the chain, far, horizon
    assert cache_files(root) == cache_files(local_root), "same asset ids and bytes as the local pre-bake"
    assert "dask: 2 workers" in err and f"at {cluster.scheduler_address}" in err
    assert "left; the scheduler runs its bakes again" in err, err
    assert f"prebake {WORLD.name}" in err and f"{summary['assets']}/{summary['assets']}" in err, err


def test_dask_prebake_skips_what_the_cache_holds(local_bake, cluster, tmp_path, capsys):
    import shutil
    root = tmp_path / "cache"
    shutil.copytree(local_bake[0], root)
    summary = prebake(WORLD, AssetCache(root), levels=(0,), dask=cluster.scheduler_address)
    assert summary["baked"] == 0 and summary["skipped"] == summary["assets"] and summary["failed"] == 0


def test_a_failing_bake_is_reported_and_counted(cluster, tmp_path, capsys):
    # a recipe the workers cannot bake is counted and named, and the run goes on
    from server import prebake as pb
    from server.bakery import Bakery
    from server.forest import Forest
    forest = Forest(WORLD, AssetCache(tmp_path / "cache"), Bakery(1))
    items = [("0" * 16, {"kind": "model", "species": "no-such-species", "seed": 0, "detail": 1.0})]

    class Bar:
        n = 0

        def update(self, k):
            self.n += k

    bar = Bar()
    counts = pb.run_dask(forest, items, cluster.scheduler_address, bar)
    assert counts == {"baked": 0, "skipped": 0, "failed": 1} and bar.n == 1
    assert "failed model " + "0" * 16 in capsys.readouterr().err
