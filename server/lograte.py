"""A logging filter that bounds the log's growth: a token bucket over all records.

A flood of connections, or of bad frames, must not fill the disk with log lines.
Records past the rate are dropped and counted; the next record let through says
how many were dropped.
"""
from __future__ import annotations

import logging
import threading
import time


class RateLimitFilter(logging.Filter):
    """Lets through ``rate`` records per second on average and ``burst`` at once."""

    def __init__(self, rate: float, burst: int):
        super().__init__()
        self.rate, self.burst = float(rate), float(burst)
        self._tokens, self._last, self.dropped = float(burst), time.monotonic(), 0
        self._lock = threading.Lock()

    def filter(self, record: logging.LogRecord) -> bool:
        """Pass the record while tokens remain; count what is dropped."""
        with self._lock:
            now = time.monotonic()
            self._tokens = min(self.burst, self._tokens + (now - self._last) * self.rate)
            self._last = now
            if self._tokens < 1:
                self.dropped += 1
                return False
            self._tokens -= 1
            dropped, self.dropped = self.dropped, 0
        if dropped:
            record.msg = f"({dropped} log records dropped by the rate limit) {record.msg}"
        return True


def limit_log_rate(rate: float, burst: int, loggers=("", "uvicorn", "uvicorn.error", "uvicorn.access")) -> None:
    """Put one shared :class:`RateLimitFilter` on every handler of ``loggers``."""
    f = RateLimitFilter(rate, burst)
    for name in loggers:
        for handler in logging.getLogger(name).handlers:
            handler.addFilter(f)
