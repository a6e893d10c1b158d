"""When to ask the server again for tiles that did not arrive whole.

The server sends each tile once per connection and asks for nothing back; it produces a
camera's tiles only when a camera arrives. So a tile the client could not decode, or one the
server skipped as busy, would stay missing until the camera moved, and with a still camera
(a paused viewer, the headless loop settling a frame) forever. The client tells the server it
dropped a tile it could not decode (a release) and sends its camera again, once the stream has
gone quiet (a camera sent while tiles still stream would cancel them, and a bake no other
client waits for with them) and after a delay that doubles with each re-ask until the camera
moves. A tile that fails to decode ``max_tries`` times in a row is given up: it is corrupt at
the source, and asking again would loop.
"""
from __future__ import annotations

import logging
import time

log = logging.getLogger("cloudforest.client")


class RetryPolicy:
    """Re-asks for tiles, with tries per tile and a doubling delay; no network or GL of its own.

    ``quiet``: seconds without an arriving tile before a re-ask is sent; ``clock`` returns
    seconds (``time.monotonic`` by default; tests pass their own).
    """

    def __init__(self, max_tries: int = 3, first_delay: float = 1.0, max_delay: float = 16.0,
                 quiet: float = 1.0, clock=time.monotonic):
        if max_tries < 1:
            raise ValueError(f"max_tries {max_tries!r} must be at least 1")
        if not 0 < first_delay <= max_delay:
            raise ValueError(f"delays must satisfy 0 < first_delay ({first_delay!r}) <= max_delay ({max_delay!r})")
        if quiet < 0:
            raise ValueError(f"quiet {quiet!r} must not be negative")
        self.max_tries, self.first_delay, self.max_delay = int(max_tries), float(first_delay), float(max_delay)
        self.quiet = float(quiet)
        self.clock = clock
        self.failures: dict = {}      # tile -> decode failures since it last arrived whole
        self.given_up: set = set()
        self.asked = 0                # re-asks sent
        self._streak = 0              # re-asks since the camera last moved
        self._due_at: float | None = None
        self._last_arrival = -float("inf")

    def decode_failed(self, ref) -> bool:
        """A tile could not be decoded: whether to ask for it again (False once it has failed
        ``max_tries`` times in a row)."""
        n = self.failures[ref] = self.failures.get(ref, 0) + 1
        if n >= self.max_tries:
            if ref not in self.given_up:
                self.given_up.add(ref)
                log.error("tile %s failed to decode %d times; not asking for it again", ref, n)
            return False
        self.ask_later()
        return True

    def ask_later(self) -> None:
        """Something the camera asked for is missing (a decode failure, a busy server): ask again
        after the current delay, unless a re-ask is already due sooner."""
        at = self.clock() + min(self.first_delay * 2 ** self._streak, self.max_delay)
        self._due_at = at if self._due_at is None else min(self._due_at, at)

    def arrived(self, ref) -> None:
        """A tile came in whole: its failures are forgotten, and the stream is not quiet yet."""
        self.failures.pop(ref, None)
        self._last_arrival = self.clock()

    def camera_moved(self) -> None:
        """A new camera went out: delays start again. A re-ask already due stays due (a release
        may reach the server after the new camera has been produced)."""
        self._streak = 0

    def due(self) -> bool:
        """Whether to send the camera again now (then the re-ask is spent)."""
        now = self.clock()
        if self._due_at is None or now < self._due_at or now - self._last_arrival < self.quiet:
            return False
        self._due_at = None
        self._streak += 1
        self.asked += 1
        return True
