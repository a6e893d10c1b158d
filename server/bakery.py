"""Runs bake jobs in worker processes, off the event loop.

One supervised worker process per slot (``--workers``), each fed from one job
queue by a task of its own, so a worker that dies (killed, out of memory),
whatever the queue holds, fails only the bake it was running: its slot starts
a fresh worker for the next job, and every other job goes on. Workers are
started with the ``spawn`` method (a process forked after an EGL context exists
hangs at its first GL call), and on the first bake, not at startup. They exit
when the bakery closes and when the server dies (see :mod:`server.worker`).

A job whose waiter has gone (its future cancelled) is dropped if still queued;
one already running finishes in its worker and its result is discarded (the
tile level bound keeps every bake short).
"""
from __future__ import annotations

import asyncio
import logging
import multiprocessing
import os
from concurrent.futures import ThreadPoolExecutor

from . import worker

log = logging.getLogger("cloudforest.bakery")
_SPAWN = multiprocessing.get_context("spawn")


class BakeError(RuntimeError):
    """A bake failed; the message says which asset and why."""


class _WorkerDied(Exception):
    pass


class _Slot:
    """One worker process (started when needed, restarted after it dies) and the task feeding it."""

    def __init__(self, index: int):
        self.index = index
        self.proc = None
        self.conn = None
        self.task: asyncio.Task | None = None
        self.current: asyncio.Future | None = None  # the job it is running

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None and self.proc.is_alive() else None

    def start(self) -> None:
        parent, child = _SPAWN.Pipe(duplex=True)
        self.proc = _SPAWN.Process(target=worker.main, args=(child, os.getpid()), daemon=True,
                                   name=f"cloudforest-bake-{self.index}")
        self.proc.start()
        child.close()  # only the worker holds its end, so its death reads as EOF here
        self.conn = parent

    def exchange(self, recipe: dict, inputs: dict) -> tuple[str, object]:
        """Send one job and wait for its answer (in a thread); _WorkerDied when the worker goes."""
        try:
            self.conn.send((recipe, inputs))
            return self.conn.recv()
        except (EOFError, OSError) as err:
            raise _WorkerDied(str(err)) from None

    def stop(self, timeout: float = 5.0) -> None:
        proc, conn, self.proc, self.conn = self.proc, self.conn, None, None
        if proc is not None:
            proc.terminate()
            proc.join(timeout)
            if proc.is_alive():
                proc.kill()
                proc.join(timeout)
        if conn is not None:  # after the worker has gone: a thread may still be reading it
            conn.close()


class Bakery:
    """Runs :func:`server.jobs.run` on ``workers`` supervised spawn-started processes."""

    def __init__(self, workers: int = 1):
        if workers < 1:
            raise ValueError(f"workers {workers!r} must be >= 1")
        self.workers = workers
        self._slots = [_Slot(i) for i in range(workers)]
        self._queue: asyncio.Queue | None = None
        self._threads: ThreadPoolExecutor | None = None

    @property
    def worker_pids(self) -> list[int]:
        """The pids of the live worker processes (for tests and the health stats)."""
        return [p for p in (s.pid for s in self._slots) if p is not None]

    def _ensure_started(self) -> asyncio.Queue:
        if self._queue is None:
            self._queue = asyncio.Queue()
            self._threads = ThreadPoolExecutor(self.workers, thread_name_prefix="bake-pipe")
        for slot in self._slots:
            if slot.task is None or slot.task.done():
                slot.task = asyncio.create_task(self._feed(slot), name=f"bake-slot-{slot.index}")
        return self._queue

    async def bake(self, recipe: dict, inputs: dict[str, bytes] | None = None) -> bytes:
        """The payload ``recipe`` bakes to; ``inputs`` maps the asset ids it names to their payloads.

        Raises :class:`BakeError` when the bake fails or its worker dies."""
        fut = asyncio.get_running_loop().create_future()
        self._ensure_started().put_nowait((recipe, inputs or {}, fut))
        return await fut

    async def _feed(self, slot: _Slot) -> None:
        loop = asyncio.get_running_loop()
        while True:
            recipe, inputs, fut = await self._queue.get()
            if fut.done():  # its waiter has gone
                continue
            kind = recipe.get("kind")
            slot.current = fut
            try:
                if slot.proc is None or not slot.proc.is_alive():
                    slot.stop()
                    slot.start()
                status, payload = await loop.run_in_executor(self._threads, slot.exchange, recipe, inputs)
            except _WorkerDied:
                log.error("bake worker %d died while baking a %s asset; starting a new one", slot.index, kind)
                await loop.run_in_executor(self._threads, slot.stop)
                if not fut.done():
                    fut.set_exception(BakeError(f"bake worker died while baking a {kind} asset"))
                continue
            except Exception as err:  # the worker could not even start
                log.exception("bake worker %d failed", slot.index)
                slot.stop()
                if not fut.done():
                    fut.set_exception(BakeError(f"baking a {kind} asset failed: {err}"))
                continue
            finally:
                slot.current = None
            if fut.done():
                continue
            if status == "ok":
                fut.set_result(payload)
            else:
                fut.set_exception(BakeError(f"baking a {kind} asset failed: {payload}"))

    def close(self) -> None:
        """Drop queued bakes and stop every worker (a later bake starts new ones)."""
        for slot in self._slots:
            if slot.task is not None:
                slot.task.cancel()
                slot.task = None
            if slot.current is not None and not slot.current.done():
                slot.current.set_exception(BakeError("the server is shutting down"))
            slot.stop()
        if self._queue is not None:
            while not self._queue.empty():
                _, _, fut = self._queue.get_nowait()
                if not fut.done():
                    fut.set_exception(BakeError("the server is shutting down"))
            self._queue = None
        if self._threads is not None:
            self._threads.shutdown(wait=False)
            self._threads = None
