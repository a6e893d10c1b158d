"""Several server processes behind one port: ``cloudforest-server serve --processes N``.

One server process streams on one event loop, so it uses at most one core. With
``--processes N`` the parent binds the listening socket and starts N children,
each a whole server (its own event loop, memory of hot tiles and bake workers)
accepting on that one socket, over the one shared disk cache (bakes of one
asset are serialised across processes by the cache's lock file). The kernel
hands each new connection to one of them; a websocket session stays with the
process that accepted it.

The parent only supervises. SIGTERM or SIGINT stops the children, and a child
that dies is started again. Each child exits when the parent dies, however it
died (a watchdog on its parent's pid, as the bake workers have), and its bake
workers follow it.
"""
from __future__ import annotations

import logging
import signal
import socket
import subprocess
import sys
import time

log = logging.getLogger("cloudforest.processes")

RESTART_DELAY_S = 1.0  # a child that dies is started again after this (no busy crash loop)
STOP_TIMEOUT_S = 10.0


def listen(host: str, port: int) -> socket.socket:
    """The listening TCP socket the children share (inheritable)."""
    family = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0][0]
    sock = socket.create_server((host, port), family=family, backlog=2048)
    sock.set_inheritable(True)
    return sock


def supervise(serve_args: list[str], processes: int, sock: socket.socket) -> int:
    """Run ``processes`` children ``serve SERVE_ARGS --fd FD --process I/N`` on ``sock`` until
    SIGTERM or SIGINT; returns the exit status."""
    stopping = False

    def stop(signum, frame):
        nonlocal stopping
        stopping = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    fd = sock.fileno()

    def start(i: int) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", "server.cli", "serve", *serve_args, "--fd", str(fd),
                                 "--process", f"{i}/{processes}"], pass_fds=(fd,))

    children = [start(i) for i in range(processes)]
    try:
        while not stopping:
            time.sleep(0.2)
            for i, child in enumerate(children):
                if child.poll() is not None and not stopping:
                    log.error("server process %d (pid %d) exited with %s; starting it again",
                              i, child.pid, child.returncode)
                    time.sleep(RESTART_DELAY_S)
                    children[i] = start(i)
    finally:
        for child in children:
            if child.poll() is None:
                child.terminate()
        deadline = time.monotonic() + STOP_TIMEOUT_S
        for child in children:
            try:
                child.wait(max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
        sock.close()
    return 0


def parse_process(text: str) -> tuple[int, int]:
    """``I/N`` -> (I, N), the index of this child among N; ValueError naming the text."""
    try:
        i, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise ValueError(f"--process {text!r} must be INDEX/COUNT") from None
    if not 0 <= i < n:
        raise ValueError(f"--process {text!r}: the index must be within 0..COUNT-1")
    return i, n


def inherited(fd: int) -> socket.socket:
    """The listening socket a child got from its parent as file descriptor ``fd``."""
    try:
        return socket.socket(fileno=fd)
    except OSError as err:
        raise ValueError(f"--fd {fd}: not a socket ({err})") from None

