"""Baked assets over REST, fetched once and kept in a local content-addressed cache."""
from __future__ import annotations

import time

import httpx

from shared.wire.blobstore import BlobStore, check_id, default_cache_dir


class AssetClient:
    """Assets by id over REST, kept in a local checksummed store so a restart downloads nothing twice."""
    def __init__(self, base_url: str, cache_dir=None, max_bytes: int = 1 << 30, timeout: float = 300.0):
        self.base_url = base_url.rstrip("/")
        self.store = BlobStore(cache_dir or default_cache_dir("cloudforest-client"), max_bytes)
        self.http = httpx.Client(timeout=timeout)
        self.downloaded = 0   # bytes fetched over the network (not from the local cache)
        self.requests = 0

    def get(self, asset_id: str, retries: int = 5) -> bytes:
        """The asset's bytes: from the local store, else from the server (retrying transport errors and 5xx with backoff)."""
        check_id(asset_id)
        data = self.store.get(asset_id)
        if data is not None:
            return data
        delay = 0.5
        for attempt in range(retries):
            try:
                r = self.http.get(f"{self.base_url}/api/assets/{asset_id}")
                self.requests += 1
                if r.status_code == 200:
                    self.downloaded += len(r.content)
                    self.store.put(asset_id, r.content)
                    return r.content
                if r.status_code < 500:
                    raise RuntimeError(f"asset {asset_id}: HTTP {r.status_code}: {r.text[:200]}")
            except httpx.TransportError:
                if attempt == retries - 1:
                    raise
            time.sleep(delay)
            delay = min(delay * 2, 5.0)
        raise RuntimeError(f"asset {asset_id}: server kept failing")

    def json(self, path: str):
        """GET a JSON document at ``path`` on the server (HTTP errors raise)."""
        r = self.http.get(self.base_url + path)
        r.raise_for_status()
        return r.json()

    def close(self):
        """Close the HTTP connection pool."""
        self.http.close()
