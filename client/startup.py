"""What the viewer says between its start and its first frame.

A new user waits here: for the local server to start, for the server to
answer, for the species' clouds and the first tiles (which the server may
bake first). Each phase prints a line when it begins and, while it lasts, a
line every few seconds, so the viewer never waits in silence. Lines go to
stderr (stdout keeps the final summary) through ``tqdm.write``, so they do
not break a progress bar.
"""
from __future__ import annotations

import math
import sys
import threading
import time
import urllib.parse

import httpx
from tqdm import tqdm

DEFAULT_PORT = 8750


def say(line: str) -> None:
    """One progress line on stderr."""
    tqdm.write(line, file=sys.stderr)


def normalise_url(text: str) -> str:
    """The server's base URL from ``--server``: ``http(s)://host[:port][/prefix]`` without a trailing slash.

    A URL without a scheme (``host:port``, ``host``) is taken as ``http://host:port``, with the
    server's default port 8750 when it names none. Raises ValueError naming the value for another scheme, no host or a bad port."""
    raw = text.strip()
    if not raw:
        raise ValueError("the server URL is empty; give one such as http://127.0.0.1:8750")
    schemeless = "://" not in raw
    url = "http://" + raw if schemeless else raw
    parts = urllib.parse.urlsplit(url)
    if parts.scheme not in ("http", "https"):
        raise ValueError(f"server URL {text!r}: scheme {parts.scheme!r} is not http or https "
                         f"(the viewer finds the websocket itself); e.g. http://127.0.0.1:8750")
    try:
        port = parts.port
    except ValueError:
        raise ValueError(f"server URL {text!r}: the port must be a number within 1..65535") from None
    if not parts.hostname:
        raise ValueError(f"server URL {text!r} names no host; e.g. http://127.0.0.1:8750")
    if port == 0:
        raise ValueError(f"server URL {text!r}: the port must be a number within 1..65535")
    if parts.query or parts.fragment:
        raise ValueError(f"server URL {text!r} takes no ?query or #fragment")
    host = f"[{parts.hostname}]" if ":" in parts.hostname else parts.hostname
    if port is None and schemeless:
        port = DEFAULT_PORT
    netloc = host if port is None else f"{host}:{port}"
    return urllib.parse.urlunsplit((parts.scheme, netloc, parts.path.rstrip("/"), "", ""))


def _reason(err: Exception) -> str:
    """A short reason for a failed attempt ('connection refused', 'no answer within 1 s', ...)."""
    if isinstance(err, httpx.ConnectTimeout | httpx.ReadTimeout):
        return "no answer within the attempt's timeout"
    text = str(err) or type(err).__name__
    for code, words in (("111", "connection refused"), ("-2", "unknown host"), ("-3", "host lookup failed"),
                        ("113", "no route to host"), ("101", "network unreachable")):
        if f"[Errno {code}]" in text:
            return words
    return text


def wait_for_server(url: str, wait: float = 15.0, attempt_timeout: float = 1.0) -> dict:
    """``GET url/api/health`` until it answers; returns the answer.

    Says at once which URL it tries, reports each failed attempt and the next retry, and gives
    up after ``wait`` s (``math.inf``: never). Raises ConnectionError (one line) when it gives up
    or when something other than a cloudforest server answers."""
    forever = math.isinf(wait)
    limit = "trying until interrupted" if forever else f"giving up after {wait:g} s; --wait for longer"
    say(f"connecting to {url} ({limit}) ...")
    t0 = time.monotonic()
    attempt, delay, reason = 0, 0.5, ""
    with httpx.Client(timeout=attempt_timeout) as http:
        while True:
            attempt += 1
            try:
                r = http.get(url + "/api/health")
            except httpx.HTTPError as err:
                reason = _reason(err)
            else:
                info = _health(r, url)
                say(f"connected to {url} after {time.monotonic() - t0:.1f} s (attempt {attempt})")
                return info
            elapsed = time.monotonic() - t0
            left = wait - elapsed - attempt_timeout  # the next attempt must end within ``wait``
            if left <= 0:
                raise ConnectionError(
                    f"no cloudforest server answers at {url} after {elapsed:.0f} s and {attempt} attempts "
                    f"({reason}); start one with `cloudforest-server serve`, leave out --server to run a "
                    f"local one, or add --wait to keep trying")
            pause = min(delay, left)
            say(f"  attempt {attempt} failed ({reason}); retrying in {pause:.1f} s")
            time.sleep(pause)
            delay = min(delay * 2, 4.0)


def _health(r: httpx.Response, url: str) -> dict:
    try:
        info = r.json() if r.status_code == 200 else None
    except ValueError:
        info = None
    if not isinstance(info, dict) or info.get("status") != "ok":
        raise ConnectionError(f"{url} answers, but not as a cloudforest server "
                              f"(GET /api/health: HTTP {r.status_code}); check the URL")
    return info


def check_world(url: str, world: str, timeout: float = 10.0) -> dict:
    """The server's spec of ``world`` (a name or id); ValueError with the server's reason when it has none."""
    r = httpx.get(f"{url}/api/worlds/{urllib.parse.quote(world, safe='')}", timeout=timeout)
    if r.status_code == 404:
        try:
            detail = r.json().get("detail", r.text)
        except ValueError:
            detail = r.text
        raise ValueError(f"the server at {url} has no world {world!r}: {detail}")
    r.raise_for_status()
    return r.json()


class Heartbeat:
    """While a phase lasts, a line every ``every`` s: the phase's name, ``status()`` and the time so far.

    A context manager; :meth:`phase` starts the next phase (printing its first line at once)."""

    def __init__(self, every: float = 3.0):
        self.every = every
        self._phase = None
        self._status = None
        self._t0 = time.monotonic()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="cloudforest-heartbeat", daemon=True)

    def phase(self, name: str, status=lambda: "") -> None:
        """Begin phase ``name``; ``status()`` (called on this object's thread) says how far it is."""
        with self._lock:
            self._phase, self._status, self._t0 = name, status, time.monotonic()
        say(f"{name} ...")

    def done(self, line: str) -> None:
        """End the current phase with ``line`` (its time is appended)."""
        with self._lock:
            elapsed = time.monotonic() - self._t0
            self._phase = None
        say(f"{line} ({elapsed:.1f} s)")

    def _run(self):
        while not self._stop.wait(self.every):
            with self._lock:
                name, status, t0 = self._phase, self._status, self._t0
            if name is None:
                continue
            try:
                detail = status()
            except Exception as err:  # a status that cannot be read must not end the viewer
                detail = f"status unavailable: {err}"
            say(f"  ... {detail + ', ' if detail else ''}{time.monotonic() - t0:.0f} s so far")

    def __enter__(self) -> Heartbeat:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
