"""Runs bake jobs in worker processes, off the event loop.

Workers are started with the ``spawn`` method: a process forked after an EGL
context exists hangs at its first GL call. A worker that dies (killed, out of
memory) breaks the pool; the failing bakes raise, nothing is written, and the
next bake starts a fresh pool.
"""
from __future__ import annotations

import asyncio
import logging
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from . import jobs

log = logging.getLogger("cloudforest.bakery")


class BakeError(RuntimeError):
    """A bake failed; the message says which asset and why."""


class Bakery:
    """Runs :func:`server.jobs.run` on ``workers`` spawn-started processes, started on the first bake."""

    def __init__(self, workers: int = 1):
        if workers < 1:
            raise ValueError(f"workers {workers!r} must be >= 1")
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:
            self._pool = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))
        return self._pool

    async def bake(self, recipe: dict, inputs: dict[str, bytes] | None = None) -> bytes:
        """The payload ``recipe`` bakes to; ``inputs`` maps the asset ids it names to their payloads.

        Raises :class:`BakeError` when the bake fails or its worker dies."""
        loop = asyncio.get_running_loop()
        try:
            data = await loop.run_in_executor(self._executor(), jobs.run, recipe, inputs)
        except BrokenProcessPool as err:
            log.error("a bake worker died while baking %s; restarting the pool", recipe.get("kind"))
            self._reset()
            raise BakeError(f"bake worker died while baking a {recipe.get('kind')} asset") from err
        except Exception as err:
            raise BakeError(f"baking a {recipe.get('kind')} asset failed: {err}") from err
        return data

    def _reset(self) -> None:
        pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=False, cancel_futures=True)

    def close(self) -> None:
        """Wait for running bakes, drop queued ones and stop the workers (a later bake starts new ones)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
