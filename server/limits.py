"""Every bound the server puts on what one client can make it hold or compute.

Each limit is refused with a documented error (docs/server.md, "Limits"): the
REST routes answer ``{"error", "detail"}``, the websocket an error frame or a
close code. The CLI sets them (``cloudforest-server serve --max-connections ...``).
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class Limits:
    """The server's bounds; the defaults suit one machine serving a few dozen viewers.

    ``origins``: extra ``Origin`` values ``/ws`` accepts besides no Origin and the
    server's own host (``"*"`` accepts any)."""

    max_connections: int = 256      # websocket sessions at once; more are closed with 1013
    idle_timeout: float = 600.0     # seconds without a client frame before a session is closed (4008)
    max_pending_bakes: int = 64     # bakes queued or running at once; more answer 503 busy
    log_rate: float = 50.0          # log records per second, on average, before lines are dropped
    log_burst: int = 200            # records let through at once before the rate applies
    origins: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self):
        for name in ("max_connections", "max_pending_bakes", "log_burst"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} {getattr(self, name)!r} must be >= 1")
        for name in ("idle_timeout", "log_rate"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} {getattr(self, name)!r} must be > 0")


def origin_allowed(origin: str | None, host: str | None, allowed: tuple[str, ...]) -> bool:
    """Whether a websocket handshake's ``Origin`` may connect: none at all (not a browser),
    the server's own ``host`` (``Host`` header), or one of ``allowed``."""
    if origin is None or "*" in allowed or origin in allowed:
        return True
    _, sep, rest = origin.partition("://")
    return bool(sep) and host is not None and rest.rstrip("/").lower() == host.lower()
