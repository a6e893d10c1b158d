"""Content-addressed files on disk, shared by the server's bake cache and the client's asset cache.

Each asset is one file ``<root>/<id[:2]>/<id>`` holding a magic, the payload's
SHA-256 and length, then the payload. Writes go to a temporary file in the
same folder and are renamed into place, so a reader sees a whole file or none;
every read checks the checksum, so a truncated or corrupted file is removed
(and fetched or baked again) rather than used. Least recently used files are
evicted when the store grows past its size bound.
"""
from __future__ import annotations

import hashlib
import logging
import os
import re
import struct
import tempfile
import time
from pathlib import Path

log = logging.getLogger("cloudforest.store")

MAGIC = b"CFA1"
_HEADER = struct.Struct("<4s32sQ")
ASSET_ID = re.compile(r"^[0-9a-f]{16,64}$")


class InvalidId(ValueError):
    """An id that is not lowercase hex of 16..64 characters; never touches the disk."""


def check_id(asset_id: str) -> str:
    if not isinstance(asset_id, str) or not ASSET_ID.fullmatch(asset_id):
        raise InvalidId(f"asset id {asset_id!r} must be 16 to 64 lowercase hex characters")
    return asset_id


def default_cache_dir(name: str = "cloudforest") -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / name


class BlobStore:
    def __init__(self, root: str | Path | None = None, max_bytes: int = 2 << 30):
        if max_bytes <= 0:
            raise ValueError(f"max_bytes {max_bytes!r} must be positive")
        self.root = Path(root) if root is not None else default_cache_dir()
        self.root.mkdir(parents=True, exist_ok=True)
        self.max_bytes = int(max_bytes)
        self.hits = 0
        self.corrupt = 0
        self._sizes: dict[str, int] = {}
        for path in self.root.glob("*/*"):
            if path.name.endswith(".tmp"):
                # Left by a process killed mid-write; a young one may belong to a
                # live writer sharing this folder, so only stale ones go.
                try:
                    if time.time() - path.stat().st_mtime > 3600:
                        path.unlink(missing_ok=True)
                except FileNotFoundError:
                    pass
            elif ASSET_ID.fullmatch(path.name):
                self._sizes[path.name] = path.stat().st_size

    # ---- files -------------------------------------------------------------------
    def path(self, asset_id: str) -> Path:
        check_id(asset_id)
        return self.root / asset_id[:2] / asset_id

    @property
    def total_bytes(self) -> int:
        return sum(self._sizes.values())

    def __contains__(self, asset_id: str) -> bool:
        return self.path(asset_id).is_file()

    def get(self, asset_id: str) -> bytes | None:
        """The payload, or None when missing or corrupt (a corrupt file is removed)."""
        path = self.path(asset_id)
        try:
            data = path.read_bytes()
        except FileNotFoundError:
            return None
        if len(data) >= _HEADER.size:
            magic, digest, length = _HEADER.unpack_from(data)
            payload = data[_HEADER.size:]
            if magic == MAGIC and length == len(payload) and hashlib.sha256(payload).digest() == digest:
                try:
                    os.utime(path)  # recency for LRU eviction
                except OSError:
                    pass
                self.hits += 1
                return payload
        log.warning("cache file %s is corrupt (%d bytes); removing it so it is baked again", path, len(data))
        self.corrupt += 1
        path.unlink(missing_ok=True)
        self._sizes.pop(asset_id, None)
        return None

    def put(self, asset_id: str, payload: bytes) -> None:
        path = self.path(asset_id)
        path.parent.mkdir(parents=True, exist_ok=True)
        header = _HEADER.pack(MAGIC, hashlib.sha256(payload).digest(), len(payload))
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=asset_id + ".", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(header)
                f.write(payload)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        self._sizes[asset_id] = len(header) + len(payload)
        self.evict()

    def evict(self) -> int:
        """Remove least recently used files until under the bound; returns how many."""
        if self.total_bytes <= self.max_bytes:
            return 0
        entries = []
        for asset_id in list(self._sizes):
            try:
                entries.append((self.path(asset_id).stat().st_mtime, asset_id))
            except FileNotFoundError:
                self._sizes.pop(asset_id, None)
        entries.sort()
        removed = 0
        for _, asset_id in entries:
            if self.total_bytes <= self.max_bytes:
                break
            self.path(asset_id).unlink(missing_ok=True)
            self._sizes.pop(asset_id, None)
            removed += 1
        return removed
