"""Release a bake's GL objects however the bake ends.

A bake worker lives for many bakes on one context: a failed bake that left
its textures and framebuffers behind would hold GPU memory until the worker dies.
"""
from __future__ import annotations

from contextlib import ExitStack
from typing import TypeVar

T = TypeVar("T")


class GLObjects(ExitStack):
    """An ExitStack of GL objects: each one :meth:`own` is given is released (last first) on exit."""

    def own(self, obj: T) -> T:
        """Release ``obj`` (anything with ``release()``) when the block ends; returns it."""
        self.callback(obj.release)
        return obj
