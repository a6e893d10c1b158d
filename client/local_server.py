"""A local ``cloudforest-server`` as a child process on a free loopback port.

The viewer, the tests and the benchmarks start one the same way: run
``python -m server.cli serve`` (a program, so the client never imports the
server), wait until ``/api/health`` answers, and stop it with terminate, then
kill. The server's output goes to a log file whose tail a failed start shows.
"""
from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

HOST = "127.0.0.1"


def free_port() -> int:
    """A loopback port nobody listens on now (the OS picks it)."""
    with socket.socket() as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def log_tail(path: Path, lines: int = 40) -> str:
    """The last ``lines`` lines of a log file, or a note that it cannot be read."""
    try:
        return "\n".join(Path(path).read_text(errors="replace").splitlines()[-lines:])
    except OSError as err:
        return f"(no log: {err})"


def log_reason(path: Path) -> str | None:
    """The reason a server gave for exiting: its last ``error:`` line (argparse's and the CLI's form)
    or, after a traceback, the exception line; None when the log holds neither."""
    try:
        lines = [ln.strip() for ln in Path(path).read_text(errors="replace").splitlines() if ln.strip()]
    except OSError:
        return None
    for ln in reversed(lines):
        if "error:" in ln:
            return ln.split("error:", 1)[1].strip()
    if any(ln.startswith("Traceback") for ln in lines):
        return lines[-1]
    return None


class ServerStartError(RuntimeError):
    """The local server exited or did not answer /api/health in time.

    The message's first line holds the server's own reason when its log gives one (also in
    ``reason``, else None); the log's tail follows."""

    def __init__(self, message: str, reason: str | None = None):
        super().__init__(message)
        self.reason = reason


class LocalServer:
    """A running ``cloudforest-server serve`` child process; started by the constructor.

    ``world``, ``cache`` and ``workers`` are passed on when given (else the
    server's defaults), then ``args`` (more ``serve`` options); ``port`` defaults to a free one. ``cwd`` is the child's
    working folder (where ``server`` must be importable when not installed).
    Use as a context manager, or call :meth:`stop`.
    """

    def __init__(self, log_path: str | Path, *, world: str | None = None, cache: str | Path | None = None,
                 port: int | None = None, workers: int | None = None, log_level: str = "warning",
                 start_timeout: float = 60.0, stop_timeout: float = 10.0, cwd: str | Path | None = None,
                 args: tuple[str, ...] = ()):
        self.port = port or free_port()
        self.url = f"http://{HOST}:{self.port}"
        self.ws_url = f"ws://{HOST}:{self.port}/ws"
        self.log_path = Path(log_path)
        self.stop_timeout = stop_timeout
        cmd = [sys.executable, "-m", "server.cli", "serve", "--port", str(self.port), "--log-level", log_level]
        if world:
            cmd += ["--world", world]
        if cache:
            cmd += ["--cache", str(cache)]
        if workers is not None:
            cmd += ["--workers", str(workers)]
        cmd += list(args)
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT, cwd=cwd)
        try:
            self._wait_healthy(start_timeout)
        except BaseException:
            self.stop()
            raise

    @property
    def pid(self) -> int:
        """The server process's id (for /proc readings)."""
        return self.proc.pid

    def _wait_healthy(self, timeout: float) -> None:
        deadline = time.time() + timeout
        while True:
            code = self.proc.poll()
            if code is not None:
                reason = log_reason(self.log_path)
                raise ServerStartError(f"the local server exited with code {code}"
                                       f"{': ' + reason if reason else ''} (log: {self.log_path})\n"
                                       f"the end of {self.log_path}:\n{log_tail(self.log_path)}", reason)
            try:
                if httpx.get(self.url + "/api/health", timeout=1).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            if time.time() > deadline:
                raise ServerStartError(f"the local server did not answer /api/health within {timeout:g} s; "
                                       f"the end of {self.log_path}:\n{log_tail(self.log_path)}")
            time.sleep(0.2)

    def health(self, timeout: float = 10.0) -> dict:
        """The server's /api/health answer (status, world, cache bytes, bakes, connections)."""
        return httpx.get(self.url + "/api/health", timeout=timeout).json()

    def stop(self) -> None:
        """Terminate the server, kill it after ``stop_timeout`` s, close its log. Safe to call twice."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(self.stop_timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._log.close()

    def __enter__(self) -> LocalServer:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
