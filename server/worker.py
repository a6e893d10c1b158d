"""The main loop of one bake worker process: jobs in over a pipe, payloads out.

A worker bakes one job at a time for its slot in :class:`server.bakery.Bakery`.
It exits when its pipe closes, and also when its parent dies however it died
(kill -9 included): a watchdog thread polls the parent's pid, because a worker
busy in a bake is not reading its pipe and would otherwise outlive the server.
"""
from __future__ import annotations

import os
import signal
import threading
import time

from shared.world.heap import keep_freed_memory

PARENT_POLL_S = 0.5


def watch_parent(parent_pid: int) -> None:
    """Exit this process (at once, no cleanup) when ``parent_pid`` is no longer its parent."""
    def watch():
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_S)
        os._exit(1)  # orphaned: re-parented to init, nobody will read what we bake
    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()


def main(conn, parent_pid: int) -> None:
    """Serve jobs ``(recipe, inputs)`` from ``conn`` until it closes; answer ``("ok", bytes)``
    or ``("error", message)`` for each."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the server's to handle; it stops us
    watch_parent(parent_pid)
    keep_freed_memory()  # bakes place plants: numpy temporaries of some MiB, again and again
    from . import jobs
    while True:
        try:
            recipe, inputs = conn.recv()
        except (EOFError, OSError):
            return
        try:
            answer = ("ok", jobs.run(recipe, inputs))
        except Exception as err:
            answer = ("error", f"{type(err).__name__}: {err}")
        try:
            conn.send(answer)
        except (BrokenPipeError, OSError):
            return
