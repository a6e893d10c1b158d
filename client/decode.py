"""Streamed tiles decoded off the render thread.

A tile frame holds compact bytes (instance records, a far tile's plant list,
a horizon tile's WebP atlases); turning them into arrays costs 1 to 50 ms, so
the render thread hands each frame to :class:`TileDecoder` and takes finished
tiles back on a later frame. Decoding is numpy and Pillow, which release the GIL
for their heavy parts.
"""
from __future__ import annotations

import logging
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from shared.cloud.asset import BillboardCloud
from shared.render.canopy import card_fill, cloud_canopy, far_tile_canopy
from shared.wire.instances import decode_instances
from shared.wire.messages import TileRef
from shared.world.far_tile import (FarTile, decode_far_plants, far_species_mask, is_plant_list, merge_far_plants,
                                   merge_far_tile)

log = logging.getLogger("cloudforest.client")


@dataclass
class Decoded:
    """One decoded tile: its reference, LOD class, payload, bytes on hand, (2, 3) culling box and,
    for a far or horizon tile with plants, the leaf-area grid it shades the ground with."""

    ref: TileRef
    lod: int
    payload: object       # dict of instance arrays, FarTile or BillboardCloud
    nbytes: int
    bounds: np.ndarray
    canopy: tuple | None = None   # shared.render.canopy's (grid, lo, size, height)
    surface: object = None        # an instance tile's plants merged as a far tile: what its canopy surface bakes


def decode_tile(world, heights: np.ndarray, coarse: list, fills: list, surface_clouds: list, ref: TileRef,
                lod: int, data: bytes) -> Decoded:
    """Decode one tile frame's ``data``; ValueError for a bad payload or kind.

    ``heights`` (S,) metres per species pads instance boxes by the crowns' reach;
    ``coarse`` is every species' coarse cloud, which a far tile's plant list merges, and
    ``fills`` their cards' covered fractions (:func:`shared.render.canopy.card_fill`);
    ``surface_clouds`` every species' cloud a canopy surface is baked from (an instance tile's
    plants, or a far tile's plant list, merged with them; a far tile sent merged bakes as it is),
    or None when the client bakes no surfaces: then nothing is merged for them.
    """
    canopy = surface = None
    if ref.kind == "instances":
        p = decode_instances(world, ref.x, ref.z, data)
        payload = {"pos": p.positions.astype(np.float32), "scale": p.scale.astype(np.float32),
                   "cos": np.cos(p.rotation).astype(np.float32), "sin": np.sin(p.rotation).astype(np.float32),
                   "species": p.species.astype(np.int64)}
        # crowns reach past their base points: pad by the largest plant's reach (frustum and
        # occlusion tests of this box must never cut a visible crown)
        reach = float(np.max(heights)) * 0.75 * (float(p.scale.max()) if len(p) else 1.0)
        lo = p.positions.min(0) - [reach, 0.5, reach] if len(p) else np.zeros(3)
        hi = p.positions.max(0) + [reach, 2 * reach, reach] if len(p) else np.ones(3)
        nbytes = sum(a.nbytes for a in payload.values())
        # the plants a canopy surface holds: those a level-0 far tile would (the ground's small
        # plants stay plants, and would cost a few kB each merged); 2 to 20 ms a tile, here and
        # not on the render thread when its surface is baked
        keep = far_species_mask(heights, 0)[p.species] if surface_clouds is not None else None
        if keep is not None and keep.any():
            surface = merge_far_tile(surface_clouds, p.positions[keep], p.rotation[keep], p.scale[keep],
                                     p.species[keep])
            nbytes += surface.nbytes
    elif ref.kind == "far":
        plants = decode_far_plants(data) if is_plant_list(data) else None
        payload = FarTile.from_bytes(data) if plants is None else merge_far_plants(plants, coarse)
        lo, hi = payload.bounds
        nbytes = payload.nbytes
        if len(payload.indices):  # 7 to 9 ms a tile: here, not on the render thread at upload
            canopy = far_tile_canopy(payload, fills)
            if surface_clouds is not None and plants is None:
                surface = payload  # sent merged: its surface bakes from it as it is
            elif surface_clouds is not None:
                surface = merge_far_tile(surface_clouds, *plants[1:])
                nbytes += surface.nbytes
    elif ref.kind == "horizon":
        payload = BillboardCloud.from_bytes(data)
        c = payload.corners.reshape(-1, 3)
        lo, hi = (c.min(0), c.max(0)) if len(c) else (np.zeros(3), np.ones(3))
        nbytes = payload.color.nbytes + payload.normal.nbytes + payload.prelit.nbytes + payload.visibility.nbytes
        if payload.n_billboards:
            canopy = cloud_canopy(payload)
    else:
        raise ValueError(f"unknown tile kind {ref.kind!r}")
    return Decoded(ref, int(lod), payload, int(nbytes), np.stack([np.asarray(lo, float), np.asarray(hi, float)]),
                   canopy, surface)


class TileDecoder:
    """Decodes tile frames on ``workers`` threads; :meth:`take` returns the finished ones.

    :meth:`configure` sets the world and coarse clouds tiles decode against (after the
    welcome and the species download); a later tile of the same reference supersedes an
    earlier one still in flight. Failures are kept in :attr:`errors` as (ref, message).
    """

    def __init__(self, workers: int = 2):
        if not 1 <= workers <= 16:
            raise ValueError(f"workers {workers!r} must be within 1..16")
        self._pool = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="cloudforest-decode")
        self._lock = threading.Lock()
        self._jobs: dict[TileRef, Future] = {}
        self._done: list[Future] = []
        self._context = None
        self.errors: list[tuple[TileRef, str]] = []
        self.bytes_by_kind: dict[str, int] = {}
        self.tiles_by_kind: dict[str, int] = {}
        self.seconds_by_kind: dict[str, float] = {}   # decode time, summed over the worker threads

    def configure(self, world, heights: np.ndarray, coarse: list, surface_clouds: list | None = None) -> None:
        """The world and clouds tiles decode against: far tiles merge ``coarse``, canopy surfaces
        ``surface_clouds`` (None, the default: the client bakes no surfaces, and no tile is
        merged for one: 2 to 20 ms a tile and about 3 kB a plant saved)."""
        self._context = (world, np.asarray(heights, np.float64), list(coarse), [card_fill(c) for c in coarse],
                         None if surface_clouds is None else list(surface_clouds))

    def submit(self, ref: TileRef, lod: int, data: bytes) -> None:
        """Queue one tile frame's payload for decoding."""
        if self._context is None:
            raise RuntimeError("TileDecoder.configure() must come before the first tile")
        self.bytes_by_kind[ref.kind] = self.bytes_by_kind.get(ref.kind, 0) + len(data)
        fut = self._pool.submit(self._timed, *self._context, ref, lod, data)
        fut.ref = ref
        with self._lock:
            self._jobs[ref] = fut
        fut.add_done_callback(self._finished)

    def _timed(self, *args) -> Decoded:
        t0 = time.perf_counter()
        d = decode_tile(*args)
        dt = time.perf_counter() - t0
        with self._lock:
            kind = d.ref.kind
            self.tiles_by_kind[kind] = self.tiles_by_kind.get(kind, 0) + 1
            self.seconds_by_kind[kind] = self.seconds_by_kind.get(kind, 0.0) + dt
        return d

    def _finished(self, fut: Future) -> None:
        with self._lock:
            self._done.append(fut)

    def take(self) -> list[Decoded]:
        """The tiles decoded since the last call (superseded ones dropped)."""
        with self._lock:
            done, self._done = self._done, []
        out = []
        for fut in done:
            with self._lock:
                if self._jobs.get(fut.ref) is not fut:
                    continue  # a newer copy of this tile is on its way
                del self._jobs[fut.ref]
            err = fut.exception()
            if err is not None:
                self.errors.append((fut.ref, str(err)))
                log.warning("tile %s could not be decoded: %s", fut.ref, err)
            else:
                out.append(fut.result())
        return out

    @property
    def pending(self) -> set:
        """The tiles submitted and not yet taken."""
        with self._lock:
            return set(self._jobs)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
